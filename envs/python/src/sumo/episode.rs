//! The dynamics of one episode on SUMO: `reset` (the driving world's placement, SUMO reloaded,
//! the IDM warm-up) and one `step` (the agents' speeds and lane-change requests sent, then their
//! rewards, observations and statuses computed from the states SUMO reports), with the agents
//! SUMO loses and the collisions that end the episode.

use std::sync::Arc;

use eftb_api::{Action, AgentStatus, EnvError};
use eftb_driving::env::{normalised_leader_gap, reward_components};
use eftb_driving::models::Idm;
use eftb_driving::observation::SAME;
use eftb_driving::{find_neighbours, write_observation, Neighbours, VehicleKind, World, OBS_DIM};
use pyo3::prelude::*;

use super::session::sumo_err;
use super::{Counters, SumoEnv};

/// What the agents ask SUMO for in one step, per agent (indexed by agent; `None` / `-1` /
/// `false` for an agent that is done or out of the network).
struct Commands {
    /// The next speed in m/s: the current one plus `dt` times the clamped acceleration, within
    /// `[0, speed_limit]`.
    speeds: Vec<Option<f64>>,
    /// The lane to change to, as SUMO's `step` takes it (`-1`: keep the lane).
    targets: Vec<i64>,
    /// The lane a change was requested to (it succeeded if the agent is on it after the step).
    requested: Vec<Option<usize>>,
    /// A change off the road, refused before SUMO sees it (a failed change).
    refused: Vec<bool>,
}

impl SumoEnv {
    /// Agent `agent`'s six sensed neighbours among the vehicles in the network now (`None`
    /// while its own vehicle is out of it).
    pub(super) fn neighbours(&self, agent: usize) -> Option<Neighbours> {
        let ego = self.states[agent]?;
        let others = self
            .states
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != agent)
            .filter_map(|(j, s)| s.map(|s| (j, s)));
        Some(find_neighbours(&self.road, &ego, others))
    }

    /// Rebuild each running agent's observation (a finished one keeps its last).
    fn refresh_obs(&mut self) {
        for i in 0..self.cfg.agents {
            if self.status[i].done() {
                continue;
            }
            if let (Some(ego), Some(nb)) = (self.states[i], self.neighbours(i)) {
                write_observation(
                    &self.road,
                    &ego,
                    &nb,
                    &mut self.obs[i * OBS_DIM..(i + 1) * OBS_DIM],
                );
            }
        }
    }

    /// Agents' speeds for one warm-up step: IDM toward their own `v*` behind their leader.
    fn warmup_speeds(&self) -> Vec<Option<f64>> {
        (0..self.cfg.agents)
            .map(|i| {
                let ego = self.states[i]?;
                let nb = self.neighbours(i)?;
                let idm = Idm::new(self.cfg.target_speed_of(i), &self.cfg.idm);
                let a = idm
                    .acceleration(ego.speed, nb.leader[SAME].map(|l| (l.gap, l.speed)))
                    .clamp(self.cfg.a_min, self.cfg.a_max);
                Some((ego.speed + self.cfg.dt * a).clamp(0.0, self.cfg.speed_limit))
            })
            .collect()
    }

    /// Terminate the running agents whose vehicle SUMO teleported (`tele`, vehicle indices) or
    /// removed, with the reason, and count them; returns those agents.
    fn lose_agents(&mut self, tele: &[usize]) -> Vec<usize> {
        let mut lost = Vec::new();
        for i in 0..self.cfg.agents {
            if self.status[i].done() {
                continue;
            }
            let reason = if tele.contains(&i) {
                Some("teleported by SUMO (stuck longer than --time-to-teleport, 300 s)")
            } else if self.states[i].is_none() {
                Some("removed from the simulation by SUMO")
            } else {
                None
            };
            if let Some(r) = reason {
                self.status[i].terminated = true;
                self.reasons[i] = Some(format!("step {}: {r}", self.step));
                self.counters.agents_lost += 1;
                lost.push(i);
            }
        }
        lost
    }

    /// A fresh episode from `seed`: the driving world's placement and desired speeds sent to
    /// SUMO, the warm-up steps run (no lane changes), the counters and rewards zeroed.
    pub(super) fn do_reset(&mut self, seed: u64) -> Result<(), EnvError> {
        let world = World::new(Arc::clone(&self.cfg), seed);
        let placed: Vec<(usize, f64, f64)> = world
            .vehicles()
            .iter()
            .map(|v| (v.lane, v.position, v.speed))
            .collect();
        let v0: Vec<Option<f64>> = world
            .vehicles()
            .iter()
            .map(|v| (v.kind != VehicleKind::Agent).then_some(v.v0))
            .collect();
        // SUMO's --seed is a 31-bit integer.
        let sumo_seed = seed % (1 << 31);
        let r = self.call(&format!("reset({seed})"), |py, sim| {
            sim.call_method1(py, "reset", (sumo_seed, placed, v0))
        })?;
        self.status.fill(AgentStatus::default());
        self.reasons.fill(None);
        Python::attach(|py| self.pull(r.bind(py)))
            .map_err(|e| Python::attach(|py| sumo_err(py, "reading the reset state", &e)))?;
        let no_lc = vec![-1i64; self.cfg.agents];
        for t in 0..self.cfg.warmup_steps {
            let speeds = self.warmup_speeds();
            let r = self.call(&format!("warm-up step {t}"), |py, sim| {
                sim.call_method1(py, "step", (speeds, no_lc.clone()))
            })?;
            Python::attach(|py| self.pull(r.bind(py)))
                .map_err(|e| Python::attach(|py| sumo_err(py, "reading a warm-up state", &e)))?;
        }
        self.step = 0;
        self.counters = Counters::default();
        self.comps.fill(0.0);
        self.fixed.fill(0.0);
        // An agent lost during the warm-up starts the episode terminated.
        self.lose_agents(&[]);
        self.refresh_obs();
        for i in 0..self.cfg.agents {
            self.gaps_before[i] = self
                .neighbours(i)
                .map_or(1.0, |nb| normalised_leader_gap(&self.cfg, &nb));
        }
        Ok(())
    }

    /// One step: the agents' commands sent to SUMO, the states read back, then the agents
    /// lost, the rewards, the observations, a collision's end of the episode and the horizon.
    pub(super) fn do_step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        let Commands {
            speeds,
            targets,
            requested,
            refused,
        } = self.commands(actions);
        let t = self.step;
        let r = self.call(&format!("step {t}"), |py, sim| {
            sim.call_method1(py, "step", (speeds, targets))
        })?;
        let (tele, coll) = Python::attach(|py| self.pull(r.bind(py)))
            .map_err(|e| Python::attach(|py| sumo_err(py, &format!("reading step {t}"), &e)))?;
        self.step += 1;
        let lost = self.lose_agents(&tele);
        self.score(&requested, &refused);
        for &i in &lost {
            self.comps[3 * i..3 * i + 3].fill(0.0);
            self.fixed[i] = 0.0;
            let _ = self.call("release", |py, sim| sim.call_method1(py, "release", (i,)));
        }
        // The agents that ran this step see its result (those lost keep their last view).
        self.refresh_obs();
        if !coll.is_empty() {
            self.end_on_collision(&coll);
        }
        if self.step >= self.cfg.horizon {
            for s in &mut self.status {
                if !s.done() {
                    s.truncated = true;
                }
            }
        }
        Ok(())
    }

    /// The running agents' commands from their actions: the acceleration clamped to
    /// `[a_min, a_max]`; a lane change to `lane + discrete` (when `discrete` is not 0) sent only
    /// if that lane exists, else refused.
    fn commands(&self, actions: &[Action]) -> Commands {
        let n = self.cfg.agents;
        let mut cmd = Commands {
            speeds: vec![None; n],
            targets: vec![-1i64; n],
            requested: vec![None; n],
            refused: vec![false; n],
        };
        for (i, a) in actions.iter().enumerate().take(n) {
            let (Some(s), false) = (self.states[i], self.status[i].done()) else {
                continue;
            };
            let accel = (a.continuous[0] as f64).clamp(self.cfg.a_min, self.cfg.a_max);
            cmd.speeds[i] = Some((s.speed + self.cfg.dt * accel).clamp(0.0, self.cfg.speed_limit));
            let d = a.discrete.unwrap_or(0);
            if d != 0 {
                let target = s.lane as i64 + d as i64;
                if (0..self.cfg.lanes as i64).contains(&target) {
                    cmd.targets[i] = target;
                    cmd.requested[i] = Some(target as usize);
                } else {
                    cmd.refused[i] = true;
                }
            }
        }
        cmd
    }

    /// With the lanes `requested` and the changes `refused` of [`Commands`]: the step's reward
    /// components and fixed terms (`r_fail` for a failed change), the
    /// lane-change counters and the running agents' mean speed; zeros for a done agent.
    fn score(&mut self, requested: &[Option<usize>], refused: &[bool]) {
        let mut speed_sum = 0.0;
        let mut running = 0usize;
        for i in 0..self.cfg.agents {
            if self.status[i].done() {
                self.comps[3 * i..3 * i + 3].fill(0.0);
                self.fixed[i] = 0.0;
                continue;
            }
            let (Some(ego), Some(nb)) = (self.states[i], self.neighbours(i)) else {
                continue;
            };
            let changed = requested[i].is_some_and(|l| ego.lane == l);
            let failed = refused[i] || (requested[i].is_some() && !changed);
            let c = reward_components(
                &self.cfg,
                self.cfg.target_speed_of(i),
                &ego,
                &nb,
                self.gaps_before[i],
                changed,
            );
            self.comps[3 * i..3 * i + 3].copy_from_slice(&c);
            self.gaps_before[i] = normalised_leader_gap(&self.cfg, &nb);
            self.fixed[i] = if failed {
                self.cfg.reward.r_fail as f32
            } else {
                0.0
            };
            self.counters.lane_changes += u64::from(changed);
            self.counters.failed_lane_changes += u64::from(failed);
            speed_sum += ego.speed;
            running += 1;
        }
        if running > 0 {
            self.counters.speed_sum += speed_sum / running as f64;
        }
    }

    /// A crash ends the episode for everyone, as in the driving world and FLOW: every running
    /// agent terminated with the colliding vehicles (`coll`, two per pair) as the reason.
    fn end_on_collision(&mut self, coll: &[usize]) {
        self.counters.collisions += coll.len() as u64 / 2;
        for i in 0..self.cfg.agents {
            if !self.status[i].done() {
                self.status[i].terminated = true;
                self.reasons[i] = Some(format!(
                    "step {}: collision reported by SUMO (vehicles {coll:?})",
                    self.step
                ));
            }
        }
    }
}
