//! The character variant's acting part. Every step the society decides together
//! ([`Policy::act_joint`]): each agent senses its neighbours (`Env::visible_agents`, the
//! learner's agents only, the first `pairs` of them in agent order), advances the ToM state of
//! each sensed pair on `[o_j, a_j]`, estimates their characters, decides whom to send to, and
//! acts on its own observation, its beliefs and the messages it received.
//!
//! An agent's hidden state is `[h (n x H), a (cd + nd)]`: the ToM GRU's states of its pairs
//! (every other agent's, held while unsensed) and its own last action as the others see it (the
//! continuous part normalised and clamped to `[-1, 1]`, the choice one-hot; zero at the start).
//! Acting alone ([`Policy::act_with_hidden`]) an agent senses nobody and receives no messages.
//! Where the environment masks choices (`Env::has_action_masks`), every draw and every
//! log-probability is over the allowed ones.

use eftb_api::{Action, Env};
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

use super::net::{CharNet, CharTomStep};
use super::pass::{CharInputs, CharPass, NONE};
use crate::mappo::choose_product;
use crate::policy::{Memory, Policy, Scratch};
use crate::team::ActionLayout;

/// The trained policy: what checkpoints save and `eftb eval` runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharPolicy {
    /// The registry name (`tom2c`).
    pub algo: String,
    /// Which variant (`character`; the target variant's policies have no such field).
    pub variant: String,
    /// The shared network.
    pub net: CharNet,
    /// The environment's action space.
    pub action: ActionLayout,
    /// The sender's Gumbel temperature.
    pub gumbel_tau: f32,
}

/// One step of a society: what the updates read back.
#[derive(Clone, Debug, Default)]
pub struct StepRecord {
    /// The policy's inputs (observations, sensed agents, noise, and the acting-time beliefs).
    pub inputs: CharInputs,
    /// Each agent's Gaussian draw in the normalised space (unclamped), `n x cd`.
    pub u: Vec<f32>,
    /// Each agent's choice index, `n` (0 without a discrete part).
    pub k: Vec<u32>,
    /// The gates, `n x P`.
    pub gates: Vec<f32>,
    /// Which agents acted, `n`.
    pub active: Vec<bool>,
    /// The allowed choices of each agent, `n x nd` (empty: the environment masks nothing).
    pub masks: Vec<bool>,
}

impl StepRecord {
    /// Agent `i`'s allowed choices (empty: all).
    pub fn mask(&self, i: usize, choices: usize) -> &[bool] {
        if self.masks.is_empty() {
            &[]
        } else {
            &self.masks[i * choices..(i + 1) * choices]
        }
    }
}

/// Buffers for [`CharPolicy::step`].
#[derive(Clone, Debug, Default)]
pub struct StepBufs {
    tom: CharTomStep,
    f: crate::nn::MlpCache,
    x: Vec<f32>,
    h: Vec<f32>,
    fp: Vec<f32>,
    visible: Vec<usize>,
    /// The policy pass of the last step.
    pub pass: CharPass,
}

/// Gumbel(0, 1) noise.
pub fn gumbel(rng: &mut dyn RngCore) -> f32 {
    let u: f32 = rng.gen_range(1e-10f32..1.0);
    -(-u.ln()).ln()
}

impl CharPolicy {
    /// Agents.
    pub fn agents(&self) -> usize {
        self.net.shape.agents
    }

    /// Length of an agent's hidden state.
    pub fn state_len(&self) -> usize {
        self.agents() * self.net.hidden() + self.net.shape.action()
    }

    /// Fill the sensed slots of every agent from `env` (`active` agents only; nobody senses an
    /// inactive agent).
    pub fn sense(&self, env: &dyn Env, active: &[bool], bufs: &mut StepBufs, out: &mut Vec<u32>) {
        let (n, p) = (self.agents(), self.net.shape.pairs);
        out.clear();
        out.resize(n * p, NONE);
        for i in 0..n {
            if !active[i] {
                continue;
            }
            env.visible_agents(i, &mut bufs.visible);
            let mut q = 0;
            for &j in &bufs.visible {
                if q < p && j < n && j != i && active[j] {
                    out[i * p + q] = j as u32;
                    q += 1;
                }
            }
        }
    }

    /// The ToM step of one instance: for every used slot of `x.sensed`, advance the pair's
    /// state in `states` (one hidden state per agent) on `[o_j, a_j]` and fill `x.tom` and
    /// `x.chat`. The own features are computed from `x.obs` here.
    pub fn tom_forward(&self, x: &mut CharInputs, states: &mut [&mut [f32]], bufs: &mut StepBufs) {
        let s = &self.net.shape;
        let (n, h, k, p, d) = (s.agents, self.net.hidden(), s.character, s.pairs, s.obs);
        let a_dim = s.action();
        x.tom.clear();
        x.tom.resize(n * p * h, 0.0);
        x.chat.clear();
        x.chat.resize(n * p * k, 0.0);
        let f = self.net.encoder.forward(&x.obs, n, &mut bufs.f);
        bufs.x.clear();
        bufs.h.clear();
        bufs.fp.clear();
        for i in 0..n {
            for q in 0..x.used(i, p) {
                let j = x.sensed[i * p + q] as usize;
                bufs.x.extend_from_slice(&x.obs[j * d..(j + 1) * d]);
                bufs.x.extend_from_slice(&states[j][n * h..n * h + a_dim]);
                bufs.h.extend_from_slice(&states[i][j * h..(j + 1) * h]);
                bufs.fp.extend_from_slice(&f[i * h..(i + 1) * h]);
            }
        }
        self.net
            .tom_step(&bufs.x, &mut bufs.h, &bufs.fp, false, &mut bufs.tom);
        let mut at = 0;
        for (i, st) in states.iter_mut().enumerate().take(n) {
            for q in 0..x.used(i, p) {
                let j = x.sensed[i * p + q] as usize;
                st[j * h..(j + 1) * h].copy_from_slice(&bufs.h[at * h..(at + 1) * h]);
                let slot = i * p + q;
                x.tom[slot * h..(slot + 1) * h]
                    .copy_from_slice(&bufs.tom.tom[at * h..(at + 1) * h]);
                x.chat[slot * k..(slot + 1) * k]
                    .copy_from_slice(&bufs.tom.chat[at * k..(at + 1) * k]);
                at += 1;
            }
        }
    }

    /// The choice of a recorded step's agent `i` (`None` without a discrete part).
    pub fn choice(&self, rec: &StepRecord, i: usize) -> Option<u32> {
        (self.net.shape.choices > 0).then(|| rec.k[i])
    }

    /// Record agent `i`'s action `(u, k)` in its state, as the others will see it.
    pub fn remember_action(&self, state: &mut [f32], u: &[f32], k: Option<u32>) {
        let s = &self.net.shape;
        let off = s.agents * self.net.hidden();
        let a = &mut state[off..off + s.action()];
        a.fill(0.0);
        for (o, v) in a.iter_mut().zip(u) {
            *o = v.clamp(-1.0, 1.0);
        }
        if let Some(k) = k {
            a[s.cont + k as usize] = 1.0;
        }
    }

    /// One step of a whole society: sense, the ToM step, the pass, the actions (sampled with
    /// `rng`, else the means and arg-maxes). `states` are advanced; with `record` the step's
    /// inputs and draws are kept.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &self,
        env: &dyn Env,
        obs: &[Vec<f32>],
        active: &[bool],
        states: &mut [&mut [f32]],
        mut rng: Option<&mut dyn RngCore>,
        bufs: &mut StepBufs,
        rec: &mut StepRecord,
        actions: &mut [Action],
    ) {
        let s = &self.net.shape;
        let (n, p, cd) = (s.agents, s.pairs, s.cont);
        let x = &mut rec.inputs;
        x.obs.clear();
        for o in obs.iter().take(n) {
            x.obs.extend_from_slice(o);
        }
        let mut sensed = std::mem::take(&mut x.sensed);
        self.sense(env, active, bufs, &mut sensed);
        x.sensed = sensed;
        self.tom_forward(x, states, bufs);
        x.noise.clear();
        if let Some(r) = rng.as_mut() {
            for slot in 0..n * p {
                let used = x.sensed[slot] != NONE;
                for _ in 0..2 {
                    x.noise.push(if used { gumbel(&mut **r) } else { 0.0 });
                }
            }
        }
        bufs.pass
            .forward(&self.net, x, self.gumbel_tau, true, false);
        rec.gates.clear();
        rec.gates.extend_from_slice(&bufs.pass.gates);
        rec.active.clear();
        rec.active.extend_from_slice(&active[..n]);
        rec.u.clear();
        rec.k.clear();
        rec.masks.clear();
        let nd = s.choices;
        if nd > 0 && env.has_action_masks() {
            rec.masks.resize(n * nd, true);
            for i in 0..n {
                env.action_mask(i, &mut rec.masks[i * nd..(i + 1) * nd]);
            }
        }
        let out_dim = s.action();
        let mut u = Vec::new();
        for i in 0..n {
            let out = &bufs.pass.out[i * out_dim..(i + 1) * out_dim];
            let r = rng.as_mut().map(|r| &mut **r as &mut dyn RngCore);
            let k = choose_product(out, &self.net.log_std, rec.mask(i, nd), r, &mut u);
            rec.u.extend_from_slice(&u[..cd]);
            rec.k.push(k.unwrap_or(0) as u32);
            self.remember_action(states[i], &u, k.map(|k| k as u32));
            if active[i] {
                actions[i] = self.to_action(&u, k);
            }
        }
    }

    /// The environment's action for a draw `u` (normalised space) and choice index `k`.
    pub fn to_action(&self, u: &[f32], k: Option<usize>) -> Action {
        let cont = self.action.scale_continuous(u);
        let disc = match (&self.action.discrete, k) {
            (Some(d), Some(k)) => Some(d.value_at(k)),
            _ => None,
        };
        Action::new(cont, disc)
    }
}

impl Policy for CharPolicy {
    fn algo(&self) -> &str {
        &self.algo
    }

    fn n_agents(&self) -> usize {
        self.agents()
    }

    fn obs_dim(&self, _agent: usize) -> usize {
        self.net.shape.obs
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
        let p = self.net.shape.pairs;
        let x = CharInputs {
            obs: obs.to_vec(),
            sensed: vec![NONE; p],
            tom: vec![0.0; p * self.net.hidden()],
            chat: vec![0.0; p * self.net.shape.character],
            noise: Vec::new(),
            ids: vec![agent as u32],
        };
        let mut pass = CharPass::default();
        pass.forward(&self.net, &x, self.gumbel_tau, false, false);
        let mut u = Vec::new();
        let k = choose_product(&pass.out, &self.net.log_std, &[], explore, &mut u);
        self.remember_action(hidden, &u, k.map(|k| k as u32));
        self.to_action(&u, k)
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
        let mut states: Vec<Vec<f32>> = (0..n).map(|i| memory.agent(i).to_vec()).collect();
        let mut rows: Vec<&mut [f32]> = states.iter_mut().map(|s| s.as_mut_slice()).collect();
        let mut bufs = StepBufs::default();
        let mut rec = StepRecord::default();
        self.step(
            env, obs, active, &mut rows, explore, &mut bufs, &mut rec, actions,
        );
        for (i, s) in states.iter().enumerate() {
            memory.agent_mut(i).copy_from_slice(s);
        }
    }

    fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("a ToM2C policy serialises")
    }
}
