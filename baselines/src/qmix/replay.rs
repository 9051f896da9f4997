//! Episode replay for one team (EPyMARL's `EpisodeBatch` without padding): each episode keeps its
//! `T + 1` observations and global states and its `T` steps of actions, rewards, activity,
//! bootstrap flags and next-step action masks. Updates sample whole episodes or single
//! transitions; a transition `(e, t)` reads rows `t` and `t + 1`.

use std::collections::VecDeque;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::config::BatchUnit;

/// One team's episode.
#[derive(Clone, Debug, Default)]
pub struct Episode {
    /// Steps stored.
    pub len: usize,
    /// `(len + 1) x m x obs_dim`.
    pub obs: Vec<f32>,
    /// `(len + 1) x state_dim` (empty when the mixer reads no state).
    pub state: Vec<f32>,
    /// `len x m`: action indices on the team's grid.
    pub actions: Vec<u32>,
    /// `len x m`: each agent's reward under its training character.
    pub rewards: Vec<f32>,
    /// `len x m`: whether the agent acted.
    pub active: Vec<bool>,
    /// `len x m`: whether the agent's next utility enters the target (acted and not terminated).
    pub boot: Vec<bool>,
    /// `len x m x n_disc`: the next state's discrete action masks (empty: nothing masked).
    pub next_mask: Vec<bool>,
}

impl Episode {
    pub fn clear(&mut self) {
        self.len = 0;
        self.obs.clear();
        self.state.clear();
        self.actions.clear();
        self.rewards.clear();
        self.active.clear();
        self.boot.clear();
        self.next_mask.clear();
    }

    /// Whether the first row (observations and state before step 0) is in.
    pub fn started(&self) -> bool {
        !self.obs.is_empty()
    }
}

/// Running mean and variance (EPyMARL's `RunningMeanStd`, the parallel update of Chan et al.).
#[derive(Clone, Debug)]
pub struct RunningMeanStd {
    pub mean: f64,
    pub var: f64,
    pub count: f64,
}

impl Default for RunningMeanStd {
    fn default() -> Self {
        Self {
            mean: 0.0,
            var: 1.0,
            count: 1e-4,
        }
    }
}

impl RunningMeanStd {
    pub fn update(&mut self, x: &[f32]) {
        if x.is_empty() {
            return;
        }
        let n = x.len() as f64;
        let bm = x.iter().map(|&v| v as f64).sum::<f64>() / n;
        let bv = x.iter().map(|&v| (v as f64 - bm).powi(2)).sum::<f64>() / n;
        let delta = bm - self.mean;
        let tot = self.count + n;
        self.mean += delta * n / tot;
        let m2 = self.var * self.count + bv * n + delta * delta * self.count * n / tot;
        self.var = m2 / tot;
        self.count = tot;
    }

    /// `(x - mean) / sqrt(var)` (a zero variance divides by 1).
    pub fn standardise(&self, x: f32) -> f32 {
        let sd = if self.var > 0.0 { self.var.sqrt() } else { 1.0 };
        ((x as f64 - self.mean) / sd) as f32
    }
}

/// A FIFO of finished episodes bounded in episodes and in transitions.
#[derive(Clone, Debug, Default)]
pub struct EpisodeBuffer {
    pub episodes: VecDeque<Episode>,
    pub max_episodes: usize,
    pub max_transitions: usize,
    transitions: usize,
    /// `prefix[e]`: transitions in the episodes before `e` (rebuilt after each push).
    prefix: Vec<usize>,
    order: Vec<usize>,
}

impl EpisodeBuffer {
    pub fn new(max_episodes: usize, max_transitions: usize) -> Self {
        Self {
            max_episodes,
            max_transitions,
            ..Self::default()
        }
    }

    pub fn n_episodes(&self) -> usize {
        self.episodes.len()
    }

    pub fn n_transitions(&self) -> usize {
        self.transitions
    }

    /// Add a finished episode, dropping the oldest ones over capacity (the newest one stays).
    pub fn push(&mut self, ep: Episode) {
        if ep.len == 0 {
            return;
        }
        self.transitions += ep.len;
        self.episodes.push_back(ep);
        while self.episodes.len() > 1
            && (self.episodes.len() > self.max_episodes || self.transitions > self.max_transitions)
        {
            if let Some(old) = self.episodes.pop_front() {
                self.transitions -= old.len;
            }
        }
        self.prefix.clear();
        let mut at = 0;
        for e in &self.episodes {
            self.prefix.push(at);
            at += e.len;
        }
    }

    /// Whether `size` units can be sampled.
    pub fn can_sample(&self, unit: BatchUnit, size: usize) -> bool {
        match unit {
            BatchUnit::Episodes => self.n_episodes() >= size,
            BatchUnit::Transitions => self.n_transitions() >= size,
        }
    }

    /// Sample transitions `(episode, step)` into `out`: `size` distinct episodes with every
    /// step of each (EPyMARL samples episodes without replacement), or `size` transitions
    /// uniformly with replacement.
    pub fn sample(
        &mut self,
        unit: BatchUnit,
        size: usize,
        rng: &mut ChaCha8Rng,
        out: &mut Vec<(usize, usize)>,
    ) {
        out.clear();
        match unit {
            BatchUnit::Episodes => {
                let n = self.n_episodes();
                self.order.clear();
                self.order.extend(0..n);
                for k in 0..size.min(n) {
                    let j = rng.gen_range(k..n);
                    self.order.swap(k, j);
                    let e = self.order[k];
                    out.extend((0..self.episodes[e].len).map(|t| (e, t)));
                }
            }
            BatchUnit::Transitions => {
                for _ in 0..size {
                    let g = rng.gen_range(0..self.transitions);
                    let e = self.prefix.partition_point(|&p| p <= g) - 1;
                    out.push((e, g - self.prefix[e]));
                }
            }
        }
    }
}
