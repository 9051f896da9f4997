//! `D kinematic` for the driving world: the authors' one-step approximation. Every other
//! vehicle moves one step kinematically (`v' = clip(v + dt a, 0, v_max)`, `x' = x + dt v'`,
//! `lane' = clip(lane + lc)`), the agents I see with their predicted actions and every other
//! vehicle (humans, agents I do not see) at constant speed in its lane; I stay where I am; my
//! observation is rebuilt from the moved vehicles with the driving crate's own observation
//! code. It reads the vehicle states from the driving world it is handed (`Env::as_any`).

use eftb_api::{Action, Env, EnvError, Params};
use eftb_driving::observation::{observation_from_neighbours, RoadView, VehicleState};
use eftb_driving::{DrivingEnv, Vehicle};

use super::think::Imagination;

pub struct KinematicImagination {
    road: RoadView,
    dt: f64,
}

impl KinematicImagination {
    /// For driving scenario `id` (`driving/ring`, ...) built with `params`.
    pub fn for_driving(id: &str, params: &Params) -> Result<Self, EnvError> {
        let env = eftb_driving::build(id, params)?;
        Ok(Self {
            road: env.road(),
            dt: env.config().dt,
        })
    }
}

impl Imagination for KinematicImagination {
    fn imagine(
        &self,
        env: &dyn Env,
        me: usize,
        predicted: &[(usize, Action)],
        out: &mut [f32],
    ) -> Result<(), EnvError> {
        let driving = env
            .as_any()
            .and_then(|a| a.downcast_ref::<DrivingEnv>())
            .ok_or_else(|| {
                EnvError::state(
                    "env",
                    "D kinematic needs a driving environment (driving/...)",
                )
            })?;
        let vehicles = driving.vehicles();
        if me >= vehicles.len() {
            return Err(EnvError::state(
                "world.vehicles",
                "fewer vehicles than agents",
            ));
        }
        let st = |v: &Vehicle| VehicleState {
            lane: v.lane,
            position: v.position,
            speed: v.speed,
        };
        let ego = st(&vehicles[me]);
        let mut others = Vec::with_capacity(vehicles.len() - 1);
        for (j, v) in vehicles.iter().enumerate() {
            if j == me {
                continue;
            }
            let (accel, lc) = predicted
                .iter()
                .find(|(k, _)| *k == j)
                .map_or((0.0, 0), |(_, a)| {
                    (
                        a.continuous.first().copied().unwrap_or(0.0) as f64,
                        a.discrete.unwrap_or(0),
                    )
                });
            others.push(self.road.advance(&st(v), accel, lc, self.dt));
        }
        observation_from_neighbours(&self.road, &ego, &others, out);
        Ok(())
    }

    fn name(&self) -> &'static str {
        "kinematic"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eft::think::ExactImagination;

    #[test]
    fn kinematic_d_is_close_to_exact_d_for_one_step() {
        let params = Params::new();
        let mut env = crate::registry::make("driving/ring", &params).unwrap();
        env.reset(3).unwrap();
        // Let the traffic get moving.
        for _ in 0..50 {
            let acts: Vec<Action> = (0..env.n_agents())
                .map(|_| Action::new(vec![1.0], Some(0)))
                .collect();
            env.step(&acts).unwrap();
        }
        let kin = KinematicImagination::for_driving("driving/ring", &params).unwrap();
        let mut vis = Vec::new();
        env.visible_agents(0, &mut vis);
        assert!(!vis.is_empty());
        let predicted: Vec<(usize, Action)> = vis
            .iter()
            .map(|&j| (j, Action::new(vec![0.5], Some(0))))
            .collect();
        let mut a = vec![0.0; 14];
        let mut b = vec![0.0; 14];
        let mut now = vec![0.0; 14];
        kin.imagine(env.as_ref(), 0, &predicted, &mut a).unwrap();
        ExactImagination
            .imagine(env.as_ref(), 0, &predicted, &mut b)
            .unwrap();
        env.observe(0, &mut now);
        // Same lane index, same own speed (ego keeps its speed in both), and the gaps within
        // one step's travel of each other.
        assert_eq!(a[13], b[13]);
        let max_step = 5.0 * 0.1 / 300.0 * 2.0 + 1e-4;
        for i in 7..13 {
            assert!(
                (a[i] - b[i]).abs() <= max_step + 0.02,
                "slot {i}: {} vs {}",
                a[i],
                b[i]
            );
        }
        // And it is an imagined future, not the present.
        assert_ne!(a, now);
    }
}
