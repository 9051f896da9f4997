//! `D kinematic`: a backend's fast approximate mental simulator (the `kinematic` capability,
//! [`eftb_api::Kinematic`]). The driving world's is the authors' one-step approximation: every
//! other vehicle moves one step kinematically (`v' = clip(v + dt a, 0, v_max)`,
//! `x' = x + dt v'`, `lane' = clip(lane + lc)`), the agents I see with their predicted actions
//! and every other vehicle (humans, agents I do not see) at constant speed in its lane; I stay
//! where I am; my observation is rebuilt from the moved vehicles with the backend's own
//! observation code. It is read from the environment each call is handed.

use eftb_api::{Action, Env, EnvError, Params};

use super::think::Imagination;

/// The kinematic `D` of whatever environment it is handed (which must offer it).
pub struct KinematicImagination {
    _private: (),
}

/// The kinematic imagination for environments like `env`, or why there is none (the message
/// names the environment and says it offers no kinematic imagination).
pub fn for_env(env: &dyn Env) -> Result<KinematicImagination, String> {
    if env.kinematic().is_some() {
        Ok(KinematicImagination { _private: () })
    } else {
        Err(no_kinematic(&env.spec().id))
    }
}

fn no_kinematic(id: &str) -> String {
    format!(
        "environment '{id}' offers no kinematic imagination (the fast approximate D; the \
         driving scenarios have it): use --imagination exact"
    )
}

impl KinematicImagination {
    /// For scenario `id` built with `params` (the name is historical: any backend offering the
    /// kinematic capability works). An unknown id or bad parameters are the registry's errors; a
    /// backend without the capability is an error saying so.
    pub fn for_driving(id: &str, params: &Params) -> Result<Self, EnvError> {
        let env = crate::registry::make(id, params)?;
        for_env(env.as_ref()).map_err(|msg| EnvError::InvalidParameter {
            name: "imagination".into(),
            value: "kinematic".into(),
            allowed: msg,
        })
    }

    /// [`for_env`] as a method.
    pub fn for_env(env: &dyn Env) -> Result<Self, String> {
        for_env(env)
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
        env.kinematic()
            .ok_or_else(|| EnvError::state("env", no_kinematic(&env.spec().id)))?
            .imagine_kinematic(me, predicted, out)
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
        // My lane and own speed are the present ones (I keep still in D kinematic); the exact
        // D keeps the lane too (null action: no lane change).
        assert_eq!(a[13], now[13]);
        assert_eq!(a[13], b[13]);
        assert_eq!(a[0], now[0], "kinematic D keeps my own speed");
        // Gaps: the exact D moves me and everyone by one step (at most v_max dt each), the
        // kinematic D moves the others only, so they agree within two steps' travel.
        let max_step = 2.0 * 5.0 * 0.1 / 300.0 + 1e-5;
        for i in 7..13 {
            assert!(
                (a[i] - b[i]).abs() <= max_step,
                "slot {i}: {} vs {} (more than {max_step})",
                a[i],
                b[i]
            );
        }
        // And it is an imagined future: the moving visible agents change some gap.
        assert!(
            (7..13).any(|i| a[i] != now[i]),
            "no gap changed: {a:?} vs {now:?}"
        );
    }

    #[test]
    fn a_backend_without_it_says_so() {
        let err = KinematicImagination::for_driving("toy/line", &Params::new())
            .err()
            .expect("toy/line has no kinematic D");
        let msg = err.to_string();
        assert!(
            msg.contains("'toy/line' offers no kinematic imagination"),
            "{msg}"
        );
        let env = crate::registry::make("toy/line", &Params::new()).unwrap();
        assert!(for_env(env.as_ref()).is_err());
        let env = crate::registry::make("driving/ring", &Params::new()).unwrap();
        assert!(for_env(env.as_ref()).is_ok());
        assert_eq!(
            env.capabilities(),
            ["render", "trace", "kinematic", "behaviour"]
        );
        // Handed an environment without it, imagine is an error, not a panic.
        let mut toy = crate::registry::make("toy/line", &Params::new()).unwrap();
        toy.reset(1).unwrap();
        let kin = for_env(env.as_ref()).unwrap();
        let mut out = vec![0.0; 3];
        assert!(kin.imagine(toy.as_ref(), 0, &[], &mut out).is_err());
    }
}
