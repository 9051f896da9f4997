//! QMIX / VDN / IQL hyperparameters and their checks. Defaults follow EPyMARL's
//! `src/config/algs/qmix.yaml` (Papoudakis et al. 2021, no RNN), see the module header.

use serde::{Deserialize, Serialize};

use crate::learner::LearnerError;
use crate::per::{PerSettings, ReplayKind};

/// How the team's per-agent utilities are combined (set by the registered algorithm).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MixerKind {
    /// QMIX: the monotonic mixing network with state-conditioned hypernetworks.
    Qmix,
    /// VDN: `Q_tot = sum_i Q_i`.
    Vdn,
    /// IQL: no mixer, one TD error per agent on its own reward.
    None,
}

impl MixerKind {
    /// The algorithm name this mixer is registered under.
    pub fn algo(self) -> &'static str {
        match self {
            MixerKind::Qmix => "qmix",
            MixerKind::Vdn => "vdn",
            MixerKind::None => "iql",
        }
    }
}

/// What the replay samples for one update.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatchUnit {
    /// `batch_size` whole episodes, every step of them (EPyMARL).
    Episodes,
    /// `batch_size` joint transitions drawn uniformly over the buffer.
    Transitions,
}

/// The agent network (EPyMARL's `agent`): `mlp` or `rnn` (fc `rnn_hidden_dim`, ReLU -> GRU ->
/// fc, over whole sampled episodes).
pub use crate::rnn::AgentKind;

/// Hyperparameters (defaults: EPyMARL's QMIX; `iql` changes lr, hidden and the epsilon schedule
/// to EPyMARL's IQL, see [`QmixConfig::for_mixer`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct QmixConfig {
    /// Set by the algorithm (`qmix`, `vdn`, `iql`).
    pub mixer: MixerKind,
    /// The agent network: `mlp` (the default) or `rnn` (EPyMARL's GRU agent).
    pub agent: AgentKind,
    /// Hidden units of the `rnn` agent's fc layer and GRU (EPyMARL's `rnn_hidden_dim`, 64).
    pub rnn_hidden_dim: usize,
    /// Hidden layers of the per-agent Q network (EPyMARL: fc 64 -> fc 64 without RNN).
    pub hidden: Vec<usize>,
    /// Adam step size of the agent network and mixer (5e-4; IQL 3e-4).
    pub lr: f32,
    /// Discount; `None` takes the environment's `spec().gamma`.
    pub gamma: Option<f32>,
    /// Exploration epsilon at frame 0 (1.0).
    pub epsilon_start: f32,
    /// Epsilon after `epsilon_anneal_frames`, and the saved policy's epsilon (0.05).
    pub epsilon_finish: f32,
    /// Frames (joint environment steps) over which epsilon falls linearly.
    pub epsilon_anneal_frames: usize,
    /// Episodes or transitions (by `batch_unit`) per update (32).
    pub batch_size: usize,
    /// Whether `batch_size` counts whole episodes (EPyMARL) or single transitions.
    pub batch_unit: BatchUnit,
    /// Replay capacity in episodes, and in joint transitions (whichever binds first).
    pub buffer_episodes: usize,
    /// Replay capacity in joint transitions (checked against memory before training).
    pub buffer_transitions: usize,
    /// Frames between updates; 0: one update at the end of every episode (EPyMARL's episode
    /// runner).
    pub update_interval: usize,
    /// Hard target update every this many gradient updates.
    pub target_update_interval: usize,
    /// Next-step action by the online network's arg-max, valued by the target network (van Hasselt).
    pub double_q: bool,
    /// Standardise rewards by a running mean and variance of the sampled rewards.
    pub standardise_rewards: bool,
    /// One gradient-norm clip over agent network and mixer together (10).
    pub grad_norm_clip: f32,
    /// One-hot agent id appended to the observation (parameter sharing within a team).
    pub agent_id: bool,
    /// QMIX mixing embedding size.
    pub mixing_embed_dim: usize,
    /// Hidden width of the two-layer hypernetworks producing the mixing weights.
    pub hypernet_embed: usize,
    /// Quantisation levels per continuous action dimension (`None`: 7 where the space has a
    /// continuous part; giving it for a space without one is an error).
    pub levels: Option<usize>,
    /// Most joint actions per agent the grid may have.
    pub max_actions: usize,
    /// `uniform` (the default) or `prioritized` replay (`crate::per`): priorities per episode
    /// under `batch_unit = episodes` (the mean |TD error| of its steps), per transition under
    /// `transitions`.
    pub replay: ReplayKind,
    /// PER priority exponent, `[0, 1]` (RLlib default 0.6).
    pub per_alpha: f64,
    /// PER importance-weight exponent at the start, `[0, 1]` (RLlib default 0.4).
    pub per_beta: f64,
    /// PER importance-weight exponent after `per_beta_steps`, `[0, 1]` (default 1, Schaul et al.).
    pub per_beta_final: f64,
    /// Frames of the linear `beta` schedule (RLlib default 20000).
    pub per_beta_steps: usize,
    /// Added to `|TD error|`, `> 0` (RLlib default 1e-6).
    pub per_eps: f64,
}

impl Default for QmixConfig {
    fn default() -> Self {
        let d = PerSettings::default();
        Self {
            mixer: MixerKind::Qmix,
            agent: AgentKind::Mlp,
            rnn_hidden_dim: 64,
            hidden: vec![64, 64],
            lr: 5e-4,
            gamma: None,
            epsilon_start: 1.0,
            epsilon_finish: 0.05,
            epsilon_anneal_frames: 50_000,
            batch_size: 32,
            batch_unit: BatchUnit::Episodes,
            buffer_episodes: 5000,
            buffer_transitions: 125_000,
            update_interval: 0,
            target_update_interval: 200,
            double_q: true,
            standardise_rewards: true,
            grad_norm_clip: 10.0,
            agent_id: true,
            mixing_embed_dim: 32,
            hypernet_embed: 64,
            levels: None,
            max_actions: 1024,
            replay: ReplayKind::Uniform,
            per_alpha: d.alpha,
            per_beta: d.beta,
            per_beta_final: d.beta_final,
            per_beta_steps: d.beta_steps,
            per_eps: d.eps,
        }
    }
}

/// Levels a continuous dimension gets when `levels` is not given.
pub const DEFAULT_LEVELS: usize = 7;

impl QmixConfig {
    /// The defaults of one algorithm: EPyMARL's QMIX for `qmix` and `vdn`; EPyMARL's IQL
    /// (`iql.yaml`: lr 3e-4, hidden 128, epsilon over 200,000 steps) for `iql`.
    pub fn for_mixer(mixer: MixerKind) -> Self {
        let base = Self {
            mixer,
            ..Self::default()
        };
        match mixer {
            MixerKind::None => Self {
                lr: 3e-4,
                hidden: vec![128, 128],
                epsilon_anneal_frames: 200_000,
                ..base
            },
            _ => base,
        }
    }

    /// Epsilon after `frames` frames: linear from start to finish over the anneal time.
    pub fn epsilon(&self, frames: usize) -> f32 {
        if self.epsilon_anneal_frames == 0 {
            return self.epsilon_finish;
        }
        let f = (frames as f64 / self.epsilon_anneal_frames as f64).min(1.0) as f32;
        self.epsilon_start + f * (self.epsilon_finish - self.epsilon_start)
    }

    /// Check ranges, naming the field and the allowed range.
    pub fn validate(&self) -> Result<(), LearnerError> {
        let algo = self.mixer.algo();
        let bad = |field: &str, allowed: &str, value: String| {
            Err(LearnerError::Config {
                algo: algo.into(),
                field: field.into(),
                allowed: allowed.into(),
                value,
            })
        };
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                "non-empty, every size > 0",
                format!("{:?}", self.hidden),
            );
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", "> 0", self.lr.to_string());
        }
        if let Some(g) = self.gamma {
            if !(0.0..=1.0).contains(&g) {
                return bad("gamma", "[0, 1]", g.to_string());
            }
        }
        for (f, v) in [
            ("epsilon_start", self.epsilon_start),
            ("epsilon_finish", self.epsilon_finish),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(f, "[0, 1]", v.to_string());
            }
        }
        for (f, v) in [
            ("batch_size", self.batch_size),
            ("buffer_episodes", self.buffer_episodes),
            ("buffer_transitions", self.buffer_transitions),
            ("target_update_interval", self.target_update_interval),
            ("mixing_embed_dim", self.mixing_embed_dim),
            ("hypernet_embed", self.hypernet_embed),
            ("max_actions", self.max_actions),
            ("rnn_hidden_dim", self.rnn_hidden_dim),
        ] {
            if v == 0 {
                return bad(f, "an integer >= 1", "0".into());
            }
        }
        if self.batch_unit == BatchUnit::Episodes && self.batch_size > self.buffer_episodes {
            return bad(
                "batch_size",
                &format!("at most buffer_episodes ({})", self.buffer_episodes),
                self.batch_size.to_string(),
            );
        }
        if self.agent == AgentKind::Rnn && self.batch_unit != BatchUnit::Episodes {
            return bad(
                "batch_unit",
                "episodes with agent = \"rnn\" (a recurrent agent is unrolled over whole episodes)",
                "transitions".into(),
            );
        }
        if !(self.grad_norm_clip.is_finite() && self.grad_norm_clip > 0.0) {
            return bad("grad_norm_clip", "> 0", self.grad_norm_clip.to_string());
        }
        if self.levels == Some(0) {
            return bad(
                "levels",
                "an integer >= 1 (grid points per continuous action dimension)",
                "0".into(),
            );
        }
        if let Err((f, allowed, v)) = self.per().check() {
            return bad(f, allowed, v);
        }
        Ok(())
    }

    /// The prioritized-replay settings of the `per_*` keys.
    pub fn per(&self) -> PerSettings {
        PerSettings {
            alpha: self.per_alpha,
            beta: self.per_beta,
            beta_final: self.per_beta_final,
            beta_steps: self.per_beta_steps,
            eps: self.per_eps,
        }
    }
}

/// Help texts for `eftb algos`.
pub fn help() -> Vec<(&'static str, &'static str)> {
    let mut h = vec![
        (
            "mixer",
            "set by the algorithm: qmix (hypernetwork mixer), vdn (sum), none (iql)",
        ),
        (
            "agent",
            "mlp (feed-forward, memoryless) or rnn (EPyMARL's GRU agent: fc -> GRU -> fc over whole episodes)",
        ),
        ("rnn_hidden_dim", "units of the rnn agent's fc and GRU (EPyMARL 64)"),
        ("hidden", "hidden layers of the per-agent Q network (agent = mlp; EPyMARL)"),
        ("lr", "Adam learning rate (EPyMARL: qmix/vdn 5e-4, iql 3e-4)"),
        ("gamma", "discount (none: the environment's)"),
        ("epsilon_start", "epsilon-greedy start, [0, 1] (EPyMARL 1.0)"),
        ("epsilon_finish", "epsilon-greedy end, [0, 1] (EPyMARL 0.05)"),
        (
            "epsilon_anneal_frames",
            "frames of the linear epsilon schedule (EPyMARL: 50000, iql 200000)",
        ),
        (
            "batch_size",
            "episodes or transitions per update (EPyMARL: 32 episodes)",
        ),
        ("batch_unit", "episodes (EPyMARL) or transitions"),
        ("buffer_episodes", "replay capacity in episodes (EPyMARL 5000)"),
        ("buffer_transitions", "replay capacity in joint transitions (125000 = EPyMARL's 5000 MPE episodes)"),
        (
            "update_interval",
            "frames between updates; 0: one update per episode (EPyMARL)",
        ),
        (
            "target_update_interval",
            "hard target update every N updates (EPyMARL: 200 episodes = 200 updates)",
        ),
        ("double_q", "double Q-learning targets (EPyMARL true)"),
        (
            "standardise_rewards",
            "standardise rewards by running mean/std (EPyMARL true)",
        ),
        ("grad_norm_clip", "gradient-norm clip (EPyMARL 10)"),
        ("agent_id", "one-hot agent id in the Q-network input (EPyMARL true)"),
        ("mixing_embed_dim", "QMIX mixing embedding (EPyMARL 32)"),
        (
            "hypernet_embed",
            "hidden width of the 2-layer hypernetworks (EPyMARL 64)",
        ),
        (
            "levels",
            "quantisation grid: levels per continuous action dim (none: 7 where there is one; e.g. driving/ring 7 accel x 3 lanes = 21 actions)",
        ),
        ("max_actions", "most joint actions per agent the grid may have"),
    ];
    h.extend(crate::per::help());
    h
}
