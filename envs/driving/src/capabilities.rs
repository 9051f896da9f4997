//! The driving world's optional capabilities ([`eftb_api::capability`]): SVG pictures
//! ([`crate::svg`]), per-vehicle traces ([`crate::trace`]), the authors' one-step kinematic
//! `D` for the EFT agent, and per-step behaviour measures with the reward ceiling
//! (`eftb diversity`), reached by the harness through `Env::render`, `Env::trace`,
//! `Env::kinematic` and `Env::behaviour`.
//!
//! ## Behaviour measures
//!
//! After each step, per agent, in the order of [`BEHAVIOUR_MEASURES`]:
//!
//! | name | value |
//! |---|---|
//! | `speed` | the agent's speed `v` (m/s) |
//! | `speed_error` | `abs(v - v*(c))` (m/s), `v*(c)` from [`crate::config::ScenarioConfig::target_speed_for`] (the `eftm` form: the `v*` of the character's largest `R1@v*` weight) |
//! | `follower_gap` | bumper-to-bumper gap (m) to the nearest follower in the agent's lane; the ring length when none is sensed (the observation's "whole ring of room") |
//! | `leader_gap` | the same toward the nearest leader |
//! | `lane_change` | 1 when a lane change was executed (started) on this step, else 0 |
//! | `failed_change` | 1 on a step that cost `r_fail` (`paper` form: a commanded lane change the world refused; `eftm` form: any command other than 0 that did not change the lane), else 0 |
//!
//! The per-step reward ceiling of a character is the sum of its weights on the `R1`-type
//! components (names `R1` or `R1@...`): `R1 = 1 - abs(v - v*) / v* <= 1`, while `R2 <= 0`,
//! `R3 <= 0` and `r_fail <= 0`. It holds when every weight is `>= 0` and `r_fail <= 0`; for other
//! characters (or a positive `r_fail`) no ceiling is given.
//!
//! ## The kinematic `D`
//!
//! Every other vehicle moves one step kinematically ([`RoadView::advance`]:
//! `v' = clip(v + dt a, 0, v_max)`, `x' = x + dt v'`, `lane' = clip(lane + lc)`): the agents in
//! `predicted` with their predicted actions (acceleration, lane change), every other vehicle
//! (humans, agents not predicted) at constant speed in its lane. The ego stays where it is (its
//! null action). Its observation is then rebuilt from the moved vehicles with the environment's
//! own observation code ([`observation_from_neighbours`]).

use std::io;

use eftb_api::{
    Action, AgentMark, Behaviour, Env, EnvError, Kinematic, Render, SvgAnimation, Trace,
};

use crate::env::DrivingEnv;
use crate::observation::{observation_from_neighbours, OBS_DIM, SAME};
use crate::road::RoadView;
use crate::trace::{write_world, TRACE_HEADER};

impl Render for DrivingEnv {
    fn svg_frame(&self, step: usize) -> Result<String, EnvError> {
        Ok(crate::svg::frame(
            self.world().ok_or(EnvError::NotReset)?,
            step,
        ))
    }

    fn svg_push(&self, anim: &mut SvgAnimation, step: usize) -> Result<(), EnvError> {
        crate::svg::push_frame(anim, self.world().ok_or(EnvError::NotReset)?, step);
        Ok(())
    }

    fn svg_frame_marked(&self, step: usize, marks: &[AgentMark]) -> Result<String, EnvError> {
        let world = self.world().ok_or(EnvError::NotReset)?;
        Ok(crate::svg::frame_marked(world, step, marks))
    }

    fn svg_push_marked(
        &self,
        anim: &mut SvgAnimation,
        step: usize,
        marks: &[AgentMark],
    ) -> Result<(), EnvError> {
        let world = self.world().ok_or(EnvError::NotReset)?;
        crate::svg::push_frame_marked(anim, world, step, marks);
        Ok(())
    }
}

impl Trace for DrivingEnv {
    fn trace_header(&self) -> String {
        TRACE_HEADER.to_string()
    }

    fn write_trace(&self, step: usize, out: &mut dyn io::Write) -> io::Result<()> {
        let world = self.world().ok_or_else(|| {
            io::Error::new(io::ErrorKind::InvalidInput, EnvError::NotReset.to_string())
        })?;
        write_world(out, world, step)
    }
}

impl Kinematic for DrivingEnv {
    fn imagine_kinematic(
        &self,
        me: usize,
        predicted: &[(usize, Action)],
        out: &mut [f32],
    ) -> Result<(), EnvError> {
        let world = self.world().ok_or(EnvError::NotReset)?;
        let vehicles = world.vehicles();
        if me >= self.config().agents {
            return Err(EnvError::state(
                "agent",
                format!("{me} is not an agent (0..{})", self.config().agents),
            ));
        }
        if out.len() != OBS_DIM {
            return Err(EnvError::state(
                "out",
                format!("{} values, the observation has {OBS_DIM}", out.len()),
            ));
        }
        let road = RoadView::of(self.config());
        let dt = self.config().dt;
        let ego = vehicles[me].state();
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
            others.push(road.advance(&v.state(), accel, lc, dt));
        }
        observation_from_neighbours(&road, &ego, &others, out);
        Ok(())
    }
}

/// The names of the driving world's behaviour measures, in order (see the module docs).
pub const BEHAVIOUR_MEASURES: [&str; 6] = [
    "speed",
    "speed_error",
    "follower_gap",
    "leader_gap",
    "lane_change",
    "failed_change",
];

impl Behaviour for DrivingEnv {
    fn measure_names(&self) -> &[&'static str] {
        &BEHAVIOUR_MEASURES
    }

    fn measure(&self, agent: usize, character: &[f32], out: &mut [f64]) -> Result<(), EnvError> {
        let world = self.world().ok_or(EnvError::NotReset)?;
        if agent >= self.config().agents {
            return Err(EnvError::state(
                "agent",
                format!("{agent} is not an agent (0..{})", self.config().agents),
            ));
        }
        if out.len() != BEHAVIOUR_MEASURES.len() {
            return Err(EnvError::state(
                "out",
                format!(
                    "{} values, the driving world has {} measures",
                    out.len(),
                    BEHAVIOUR_MEASURES.len()
                ),
            ));
        }
        let v = &world.vehicles()[agent];
        let nb = world.neighbours(agent);
        let length = self.config().length;
        out[0] = v.speed;
        out[1] = (v.speed - self.config().target_speed_for(agent, character)).abs();
        out[2] = nb.follower[SAME].map_or(length, |f| f.gap);
        out[3] = nb.leader[SAME].map_or(length, |l| l.gap);
        out[4] = f64::from(u8::from(v.lane_change != 0));
        out[5] = f64::from(u8::from(self.change_failed(agent)));
        Ok(())
    }

    fn step_reward_ceiling(&self, _agent: usize, character: &[f32]) -> Option<f64> {
        let names = &self.spec().reward_components;
        if character.len() != names.len()
            || character.iter().any(|c| !(c.is_finite() && *c >= 0.0))
            || self.config().reward.r_fail > 0.0
        {
            return None;
        }
        Some(
            names
                .iter()
                .zip(character)
                .filter(|(n, _)| *n == "R1" || n.starts_with("R1@"))
                .map(|(_, c)| f64::from(*c))
                .sum(),
        )
    }
}

#[cfg(test)]
mod tests {
    use eftb_api::{Env, Params};

    use super::*;

    #[test]
    fn behaviour_measures_follow_the_world_and_the_ceiling_is_the_r1_weight() {
        let mut env = crate::build("ring", &Params::new()).unwrap();
        let b = env.behaviour().unwrap();
        let mut out = [0.0; 6];
        assert!(
            b.measure(0, &[1.75, 0.3, 0.3], &mut out).is_err(),
            "before reset"
        );
        env.reset(4).unwrap();
        env.step(&vec![Action::new(vec![0.5], Some(1)); env.n_agents()])
            .unwrap();
        let b = env.behaviour().unwrap();
        assert_eq!(b.measure_names(), BEHAVIOUR_MEASURES);
        for i in 0..env.n_agents() {
            b.measure(i, &[1.75, 0.3, 0.3], &mut out).unwrap();
            let v = &env.vehicles()[i];
            assert_eq!(out[0], v.speed);
            assert!((out[1] - (v.speed - 3.5).abs()).abs() < 1e-12);
            assert!(out[2] >= 0.0 && out[2] <= 300.0 && out[3] >= 0.0 && out[3] <= 300.0);
            assert_eq!(out[4], f64::from(u8::from(v.lane_change != 0)));
            assert_eq!(out[5], f64::from(u8::from(v.lane_change_failed)));
            // Executed and refused are exclusive.
            assert!(out[4] + out[5] <= 1.0);
        }
        assert!(b.measure(99, &[1.75, 0.3, 0.3], &mut out).is_err());
        assert_eq!(b.step_reward_ceiling(0, &[1.75, 0.3, 0.3]), Some(1.75));
        assert_eq!(b.step_reward_ceiling(0, &[1.75, -0.3, 0.3]), None);
        assert!(env.capabilities().contains(&"behaviour"));
        // The per-step reward never exceeds the ceiling.
        let mut env = crate::build("ring", &Params::new()).unwrap();
        env.reset(5).unwrap();
        for _ in 0..50 {
            env.step(&vec![Action::new(vec![0.2], Some(-1)); env.n_agents()])
                .unwrap();
            for i in 0..env.n_agents() {
                let c = [2.0, 0.5, 0.1];
                let ceil = env.behaviour().unwrap().step_reward_ceiling(i, &c).unwrap();
                assert!(f64::from(env.reward_with(i, &c)) <= ceil + 1e-6);
            }
        }
    }

    #[test]
    fn ring_eftm_measures_take_v_star_from_the_character_and_failed_changes_as_charged() {
        let mut env = crate::build("ring-eftm", &Params::new()).unwrap();
        env.reset(6).unwrap();
        let (slow, fast) = ([1.8f32, 0.0, 0.3, 0.3], [0.0f32, 1.8, 0.3, 0.3]);
        let mut out = [0.0; 6];
        let (mut failed, mut changed) = (0, 0);
        for t in 0..200 {
            // Lane-change commands every other step: some change the lane, some do not.
            let cmd = if t % 2 == 0 { 1 } else { 0 };
            env.step(&vec![Action::new(vec![0.5], Some(cmd)); env.n_agents()])
                .unwrap();
            let b = env.behaviour().unwrap();
            let v = env.vehicles()[0].clone();
            b.measure(0, &slow, &mut out).unwrap();
            assert_eq!(out[0], v.speed);
            assert!((out[1] - (v.speed - 3.5).abs()).abs() < 1e-12, "v* = 3.5");
            // The authors' failed change: a command that did not change the lane, exactly the
            // steps charged r_fail.
            let charged = env.fixed_reward(0) != 0.0;
            assert_eq!(out[5], f64::from(u8::from(charged)), "step {t}");
            assert_eq!(charged, cmd != 0 && v.lane_change == 0, "step {t}");
            failed += usize::from(charged);
            changed += usize::from(out[4] == 1.0);
            b.measure(0, &fast, &mut out).unwrap();
            assert!((out[1] - (v.speed - 4.0).abs()).abs() < 1e-12, "v* = 4.0");
            // The per-step reward never exceeds the ceiling c1.
            for c in [slow, fast] {
                let ceil = b.step_reward_ceiling(0, &c).unwrap();
                assert!((ceil - 1.8).abs() < 1e-6);
                assert!(f64::from(env.reward_with(0, &c)) <= ceil + 1e-6);
            }
        }
        assert!(
            failed > 0 && changed > 0,
            "failed {failed}, changed {changed}"
        );
    }
}
