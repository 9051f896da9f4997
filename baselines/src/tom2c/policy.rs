//! ToM2C's acting part: the network, the target layout of the environment and the executor.
//!
//! An agent decides every `keep` steps (its first step included): a ToM step over its pairs,
//! then, acting with the others ([`Policy::act_joint`]), the sender's gates, the messages and
//! the actor's choice of one target; between decisions the scripted executor moves it toward
//! the target chosen last. An agent's hidden state is `[h (n x H), prev (2 (n - 1)), pos (2),
//! target, t]`: the ToM GRU's states of its pairs, the other agents' relative positions and its
//! own position at its last decision (from which the pair input's second half, the other's
//! displacement since, is computed), the target and the steps taken.
//! Acting alone ([`Policy::act_with_hidden`]) an agent has no messages (`cnt = 0`, as when
//! nobody sends) and senses every other agent (simple_spread's sensing).

use eftb_api::{Action, Env};
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

use super::net::{Perception, Tom2cNet, TomStep, PAIR_INPUT};
use super::pass::{PolicyPass, StepInputs};
use super::targets::TargetLayout;
use crate::policy::{Memory, Policy, Scratch};

/// The trained policy: what checkpoints save and `eftb eval` runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tom2cPolicy {
    /// The registry name (`tom2c`).
    pub algo: String,
    /// The shared network.
    pub net: Tom2cNet,
    /// Where the targets are in the observations.
    pub layout: TargetLayout,
    /// Steps per decision.
    pub keep: usize,
    /// The sender's Gumbel temperature.
    pub gumbel_tau: f32,
}

/// One decision of some agent rows: what the update and the ToM update read back.
#[derive(Clone, Debug, Default)]
pub struct Decision {
    /// The policy's inputs.
    pub inputs: StepInputs,
    /// The ToM pair inputs, `rows x n x 4`.
    pub tom_x: Vec<f32>,
    /// The ToM GRU's outputs, `rows x n x H`.
    pub tom: Vec<f32>,
    /// The beliefs, `rows x n x m`.
    pub p: Vec<f32>,
    /// The Gumbel noise of the edges, `rows x n x 2` (empty: none).
    pub noise: Vec<f32>,
    /// The chosen targets, `rows`.
    pub targets: Vec<usize>,
    /// The gates `e_ij`, `rows x n` (zeros acting alone).
    pub gates: Vec<f32>,
}

/// Buffers for [`Tom2cPolicy::decide`].
#[derive(Clone, Debug, Default)]
pub struct DecideBufs {
    perception: Perception,
    tom: TomStep,
    h: Vec<f32>,
    /// The policy pass of the last decision.
    pub pass: PolicyPass,
}

impl Tom2cPolicy {
    /// Agents.
    pub fn agents(&self) -> usize {
        self.net.agents
    }

    /// Length of an agent's hidden state.
    pub fn state_len(&self) -> usize {
        let n = self.agents();
        n * self.net.hidden() + 2 * (n - 1) + 4
    }

    fn steps_taken(&self, hidden: &[f32]) -> usize {
        hidden[self.state_len() - 1] as usize
    }

    /// Whether an agent with this state decides on its next step.
    pub fn decides_now(&self, hidden: &[f32]) -> bool {
        self.steps_taken(hidden).is_multiple_of(self.keep)
    }

    /// The target an agent with this state moves toward.
    pub fn target_of(&self, hidden: &[f32]) -> usize {
        hidden[self.state_len() - 2] as usize
    }

    /// Decide for the agent rows `agents` (with `joint`, whole instances in agent order) on
    /// their observations `obs`, sensing `visible` (`rows x n`), from their states `hidden`,
    /// which the call advances (ToM states, last positions, target; not the step count). With
    /// `rng` the Gumbel gates and the targets are sampled, else the gates are the edges'
    /// arg-max and the targets the policy's.
    #[allow(clippy::too_many_arguments)]
    pub fn decide(
        &self,
        agents: &[usize],
        obs: &[&[f32]],
        visible: &[bool],
        hidden: &mut [&mut [f32]],
        mut rng: Option<&mut dyn RngCore>,
        joint: bool,
        bufs: &mut DecideBufs,
        out: &mut Decision,
    ) {
        let (n, m, h) = (self.agents(), self.net.targets, self.net.hidden());
        let rows = agents.len();
        let lay = &self.layout;
        let x = &mut out.inputs;
        x.rel.clear();
        x.others.clear();
        x.cover.clear();
        x.visible.clear();
        x.visible.extend_from_slice(visible);
        out.tom_x.clear();
        bufs.h.clear();
        for (r, &i) in agents.iter().enumerate() {
            let o = obs[r];
            for k in 0..m {
                x.rel.extend_from_slice(&lay.target(o, k));
            }
            x.others.extend_from_slice(lay.others(o));
            x.cover.push(lay.cover(o));
            let st = &hidden[r];
            let first = self.steps_taken(st) == 0;
            let prev = &st[n * h..n * h + 2 * (n - 1)];
            let pos = lay.position(o);
            let last = &st[n * h + 2 * (n - 1)..n * h + 2 * n];
            // j's displacement since the last decision: the change of its relative position
            // plus this agent's own displacement (both observed).
            let own = [pos[0] - last[0], pos[1] - last[1]];
            for j in 0..n {
                if j == i || !visible[r * n + j] {
                    out.tom_x.extend_from_slice(&[0.0; PAIR_INPUT]);
                    continue;
                }
                let rel = lay.other(o, i, j);
                let s = if j < i { j } else { j - 1 };
                let d = if first {
                    [0.0, 0.0]
                } else {
                    [
                        rel[0] - prev[2 * s] + own[0],
                        rel[1] - prev[2 * s + 1] + own[1],
                    ]
                };
                out.tom_x.extend_from_slice(&[rel[0], rel[1], d[0], d[1]]);
            }
            bufs.h.extend_from_slice(&st[..n * h]);
        }
        self.net.perceive(&x.rel, rows, &mut bufs.perception);
        let pc = &bufs.perception.attention;
        self.net.tom_step(
            &out.tom_x,
            &mut bufs.h,
            &pc.z,
            &pc.global,
            rows,
            false,
            &mut bufs.tom,
        );
        out.tom.clone_from(&bufs.tom.tom);
        out.p.clone_from(&bufs.tom.p);
        out.noise.clear();
        if joint {
            if let Some(r) = rng.as_deref_mut() {
                for _ in 0..rows * n * 2 {
                    // Gumbel(0, 1) = -ln(-ln u), u in (0, 1).
                    let u: f64 = r.gen_range(f64::EPSILON..1.0);
                    out.noise.push(-((-(u.ln())).ln()) as f32);
                }
            }
        }
        bufs.pass.forward(
            &self.net,
            x,
            &out.tom,
            &out.p,
            &out.noise,
            self.gumbel_tau,
            joint,
            false,
        );
        out.gates.clone_from(&bufs.pass.gates);
        out.targets.clear();
        for r in 0..rows {
            let pi = &bufs.pass.pi[r * m..(r + 1) * m];
            let k = choose(pi, rng.as_deref_mut());
            out.targets.push(k);
            let st = &mut hidden[r];
            st[..n * h].copy_from_slice(&bufs.h[r * n * h..(r + 1) * n * h]);
            st[n * h..n * h + 2 * (n - 1)]
                .copy_from_slice(&x.others[r * 2 * (n - 1)..(r + 1) * 2 * (n - 1)]);
            st[n * h + 2 * (n - 1)..n * h + 2 * n].copy_from_slice(&lay.position(obs[r]));
            let len = self.state_len();
            st[len - 2] = k as f32;
        }
    }

    /// The executor's action for an agent with state `hidden` on `obs`; counts the step.
    pub fn execute(&self, obs: &[f32], hidden: &mut [f32]) -> Action {
        let k = self.target_of(hidden);
        let len = self.state_len();
        hidden[len - 1] += 1.0;
        Action::discrete(self.layout.executor(obs, k))
    }

    /// Which agents each agent senses now, as `rows x n` flags.
    pub fn sensing(&self, env: &dyn Env, out: &mut Vec<bool>) {
        let n = self.agents();
        out.clear();
        out.resize(n * n, false);
        let mut v = Vec::new();
        for i in 0..n {
            env.visible_agents(i, &mut v);
            for &j in &v {
                if j < n && j != i {
                    out[i * n + j] = true;
                }
            }
        }
    }
}

/// A target from the policy `pi`: drawn with `rng`, else its arg-max (the first of ties).
fn choose<R: RngCore + ?Sized>(pi: &[f32], rng: Option<&mut R>) -> usize {
    let m = pi.len();
    match rng {
        Some(g) => {
            let u: f32 = g.gen_range(0.0..1.0);
            let mut acc = 0.0;
            for (k, &q) in pi.iter().enumerate() {
                acc += q;
                if u < acc {
                    return k;
                }
            }
            m - 1
        }
        None => (1..m).fold(0, |best, k| if pi[k] > pi[best] { k } else { best }),
    }
}

impl Policy for Tom2cPolicy {
    fn algo(&self) -> &str {
        &self.algo
    }

    fn n_agents(&self) -> usize {
        self.agents()
    }

    fn obs_dim(&self, _agent: usize) -> usize {
        self.layout.obs_dim
    }

    fn act(
        &self,
        agent: usize,
        obs: &[f32],
        character: &[f32],
        explore: Option<&mut dyn RngCore>,
        scratch: &mut Scratch,
    ) -> Action {
        let mut h = vec![0.0; self.state_len()];
        self.act_with_hidden(agent, obs, character, &mut h, explore, scratch)
    }

    fn hidden_dim(&self, _agent: usize) -> usize {
        self.state_len()
    }

    fn act_with_hidden(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        hidden: &mut [f32],
        explore: Option<&mut dyn RngCore>,
        _scratch: &mut Scratch,
    ) -> Action {
        if self.decides_now(hidden) {
            let n = self.agents();
            let visible: Vec<bool> = (0..n).map(|j| j != agent).collect();
            let mut bufs = DecideBufs::default();
            let mut d = Decision::default();
            let mut rows = [&mut *hidden];
            self.decide(
                &[agent],
                &[obs],
                &visible,
                &mut rows,
                explore,
                false,
                &mut bufs,
                &mut d,
            );
        }
        self.execute(obs, hidden)
    }

    fn acts_jointly(&self) -> bool {
        true
    }

    fn act_joint(
        &self,
        env: &dyn Env,
        obs: &[Vec<f32>],
        _characters: &[Vec<f32>],
        active: &[bool],
        memory: &mut Memory,
        explore: Option<&mut dyn RngCore>,
        _scratch: &mut Scratch,
        actions: &mut [Action],
    ) {
        let n = self.agents();
        if self.decides_now(memory.agent(0)) {
            let mut visible = Vec::new();
            self.sensing(env, &mut visible);
            let agents: Vec<usize> = (0..n).collect();
            let views: Vec<&[f32]> = obs.iter().map(|o| o.as_slice()).collect();
            let mut states: Vec<Vec<f32>> = (0..n).map(|i| memory.agent(i).to_vec()).collect();
            let mut rows: Vec<&mut [f32]> = states.iter_mut().map(|s| s.as_mut_slice()).collect();
            let mut bufs = DecideBufs::default();
            let mut d = Decision::default();
            self.decide(
                &agents, &views, &visible, &mut rows, explore, true, &mut bufs, &mut d,
            );
            for (i, s) in states.iter().enumerate() {
                memory.agent_mut(i).copy_from_slice(s);
            }
        }
        for i in 0..n {
            let a = self.execute(&obs[i], memory.agent_mut(i));
            if active[i] {
                actions[i] = a;
            }
        }
    }

    fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("a ToM2C policy serialises")
    }
}
