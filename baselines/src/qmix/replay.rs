//! Episode replay for one team (EPyMARL's `EpisodeBatch` without padding): each episode keeps its
//! `T + 1` observations and global states and its `T` steps of actions, rewards, activity,
//! bootstrap flags and next-step action masks. Updates sample whole episodes or single
//! transitions; a transition `(e, t)` reads rows `t` and `t + 1`.

use std::collections::VecDeque;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::config::BatchUnit;
use crate::per::{PerSettings, Prioritized};

/// Prioritized replay over an episode FIFO: one priority per episode or per transition (the
/// batch unit), in ring slots numbered by arrival (`seq % capacity`), so the live items (the
/// newest ones) never share a slot.
#[derive(Clone, Debug)]
struct EpisodePriorities {
    unit: BatchUnit,
    tree: Prioritized,
    /// Arrival numbers of the front episode and of its first transition.
    first_episode: usize,
    first_transition: usize,
    /// The last draw: per sampled unit, its slot and its run of rows in the batch.
    drawn: Vec<(usize, usize, usize)>,
    slots: Vec<usize>,
    weights: Vec<f32>,
    td: Vec<f32>,
}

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
    /// Empty the episode, keeping its allocations.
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
    /// Mean of the values seen (0 at first).
    pub mean: f64,
    /// Population variance of the values seen (1 at first).
    pub var: f64,
    /// Values seen, starting at `1e-4` (EPyMARL's epsilon) so the first update is well defined.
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
    /// Fold in a batch of values (no-op when empty).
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
    /// The stored episodes, oldest first.
    pub episodes: VecDeque<Episode>,
    /// Capacity in episodes.
    pub max_episodes: usize,
    /// Capacity in transitions (steps over all stored episodes).
    pub max_transitions: usize,
    transitions: usize,
    /// `prefix[e]`: transitions in the episodes before `e` (rebuilt after each push).
    prefix: Vec<usize>,
    order: Vec<usize>,
    per: Option<EpisodePriorities>,
}

impl EpisodeBuffer {
    /// An empty uniform-replay FIFO with these capacities.
    pub fn new(max_episodes: usize, max_transitions: usize) -> Self {
        Self {
            max_episodes,
            max_transitions,
            ..Self::default()
        }
    }

    /// The same FIFO, sampled by prioritized replay over `unit`s (episodes or transitions).
    pub fn prioritized(
        max_episodes: usize,
        max_transitions: usize,
        unit: BatchUnit,
        settings: PerSettings,
    ) -> Self {
        let cap = match unit {
            BatchUnit::Episodes => max_episodes,
            BatchUnit::Transitions => max_transitions,
        };
        Self {
            per: Some(EpisodePriorities {
                unit,
                tree: Prioritized::new(cap.max(1), settings),
                first_episode: 0,
                first_transition: 0,
                drawn: Vec::new(),
                slots: Vec::new(),
                weights: Vec::new(),
                td: Vec::new(),
            }),
            ..Self::new(max_episodes, max_transitions)
        }
    }

    /// Whether sampling is prioritized.
    pub fn is_prioritized(&self) -> bool {
        self.per.is_some()
    }

    /// Episodes stored.
    pub fn n_episodes(&self) -> usize {
        self.episodes.len()
    }

    /// Transitions (steps) over all stored episodes.
    pub fn n_transitions(&self) -> usize {
        self.transitions
    }

    /// Add a finished episode, dropping the oldest ones over capacity (the newest one stays).
    pub fn push(&mut self, ep: Episode) {
        if ep.len == 0 {
            return;
        }
        self.transitions += ep.len;
        let new_len = ep.len;
        self.episodes.push_back(ep);
        while self.episodes.len() > 1
            && (self.episodes.len() > self.max_episodes || self.transitions > self.max_transitions)
        {
            if let Some(old) = self.episodes.pop_front() {
                self.transitions -= old.len;
                if let Some(p) = &mut self.per {
                    p.evict(old.len);
                }
            }
        }
        if let Some(p) = &mut self.per {
            p.admit(self.episodes.len(), self.transitions, new_len);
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

    /// Prioritized replay: draw `size` units (episodes with every step, or transitions) by
    /// stratified segments at `step` (for `beta`), into `out` as [`EpisodeBuffer::sample`] does
    /// and into `weights` each row's importance weight (an episode's steps share its weight).
    /// Panics on a uniform buffer.
    pub fn sample_prioritized(
        &mut self,
        size: usize,
        step: usize,
        rng: &mut ChaCha8Rng,
        out: &mut Vec<(usize, usize)>,
        weights: &mut Vec<f32>,
    ) {
        let n_units = match self.per.as_ref().expect("a prioritized buffer").unit {
            BatchUnit::Episodes => self.n_episodes(),
            BatchUnit::Transitions => self.n_transitions(),
        };
        let p = self.per.as_mut().expect("a prioritized buffer");
        let cap = p.tree.capacity();
        let n_units = n_units.min(cap);
        p.tree
            .sample(size, n_units, step, rng, &mut p.slots, &mut p.weights);
        out.clear();
        weights.clear();
        p.drawn.clear();
        for (&slot, &w) in p.slots.iter().zip(&p.weights) {
            let start = out.len();
            match p.unit {
                BatchUnit::Episodes => {
                    let e = (slot + cap - p.first_episode % cap) % cap;
                    out.extend((0..self.episodes[e].len).map(|t| (e, t)));
                }
                BatchUnit::Transitions => {
                    let mut g = (slot + cap - p.first_transition % cap) % cap;
                    // A lone episode longer than the capacity: its last `cap` steps.
                    let skip = self.transitions.saturating_sub(cap);
                    if g < skip {
                        g += (skip - g).div_ceil(cap) * cap;
                    }
                    let e = self.prefix.partition_point(|&q| q <= g) - 1;
                    out.push((e, g - self.prefix[e]));
                }
            }
            weights.extend(std::iter::repeat_n(w, out.len() - start));
            p.drawn.push((slot, start, out.len() - start));
        }
    }

    /// Prioritized replay: the new `|TD error|` of every row of the last prioritized draw
    /// (`NaN` where a row has none); a unit's priority is the mean over its rows that have one.
    pub fn update_priorities(&mut self, td_abs: &[f32]) {
        let Some(p) = &mut self.per else { return };
        p.td.clear();
        for &(_, start, n) in &p.drawn {
            let (mut s, mut k) = (0.0f32, 0usize);
            for &d in &td_abs[start..start + n] {
                if d.is_finite() {
                    s += d;
                    k += 1;
                }
            }
            p.td.push(if k > 0 { s / k as f32 } else { f32::NAN });
        }
        p.slots.clear();
        p.slots.extend(p.drawn.iter().map(|d| d.0));
        p.tree.update(&p.slots, &p.td);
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

impl EpisodePriorities {
    /// The front episode (`len` steps) left the buffer.
    fn evict(&mut self, len: usize) {
        let cap = self.tree.capacity();
        match self.unit {
            BatchUnit::Episodes => self.tree.remove(self.first_episode % cap),
            BatchUnit::Transitions => {
                for g in self.first_transition..self.first_transition + len {
                    self.tree.remove(g % cap);
                }
            }
        }
        self.first_episode += 1;
        self.first_transition += len;
    }

    /// The newest episode (`len` steps) arrived; the buffer now holds `episodes` episodes and
    /// `transitions` transitions. Its unit(s) get the largest priority so far. A lone episode
    /// longer than the transition capacity keeps only its last `capacity` steps drawable.
    fn admit(&mut self, episodes: usize, transitions: usize, len: usize) {
        let cap = self.tree.capacity();
        match self.unit {
            BatchUnit::Episodes => self.tree.insert((self.first_episode + episodes - 1) % cap),
            BatchUnit::Transitions => {
                let end = self.first_transition + transitions;
                for g in (end - len).max(end.saturating_sub(cap))..end {
                    self.tree.insert(g % cap);
                }
            }
        }
    }
}
