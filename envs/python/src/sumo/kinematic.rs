//! [`Kinematic`] for SUMO: an agent's observation after one imagined step, each vehicle moved by
//! the driving world's kinematic rule from the states SUMO last reported (no second simulation).

use eftb_api::{Action, EnvError, Kinematic};
use eftb_driving::{find_neighbours, write_observation, OBS_DIM};

use super::SumoEnv;

/// The authors' one-step kinematic `D` on SUMO's vehicle states, with the driving world's
/// rule ([`eftb_driving::RoadView::advance`]): it needs no second simulation.
impl Kinematic for SumoEnv {
    fn imagine_kinematic(
        &self,
        me: usize,
        predicted: &[(usize, Action)],
        out: &mut [f32],
    ) -> Result<(), EnvError> {
        if !self.started {
            return Err(EnvError::NotReset);
        }
        if me >= self.cfg.agents {
            return Err(EnvError::state(
                "agent",
                format!("{me} is not an agent (0..{})", self.cfg.agents),
            ));
        }
        if out.len() != OBS_DIM {
            return Err(EnvError::state(
                "out",
                format!("{} values, the observation has {OBS_DIM}", out.len()),
            ));
        }
        let Some(ego) = self.states[me] else {
            out.copy_from_slice(&self.obs[me * OBS_DIM..(me + 1) * OBS_DIM]);
            return Ok(());
        };
        let others = self
            .states
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != me)
            .filter_map(|(j, s)| s.map(|s| (j, s)))
            .map(|(j, s)| {
                let (accel, lc) =
                    predicted
                        .iter()
                        .find(|(k, _)| *k == j)
                        .map_or((0.0, 0), |(_, a)| {
                            (
                                a.continuous.first().copied().unwrap_or(0.0) as f64,
                                a.discrete.unwrap_or(0),
                            )
                        });
                (j, self.road.advance(&s, accel, lc, self.cfg.dt))
            });
        let nb = find_neighbours(&self.road, &ego, others);
        write_observation(&self.road, &ego, &nb, out);
        Ok(())
    }
}
