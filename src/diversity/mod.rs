//! `eftb diversity`: how much the character shapes behaviour and return, for any
//! character-conditioned policy.
//!
//! ## What is run
//!
//! * **Characters** ([`Selection`]): `corners+centre` (every corner of the checkpoint's
//!   character space's box, then its centre), `grid:N` (`N` evenly spaced values per
//!   component, bounds included), or a JSON list of characters from a file (`@FILE`). A
//!   component whose range is one value gives one value. Of a union of boxes each box in turn
//!   (its corners then its centre, or its grid; a point two boxes share is kept once), so
//!   `driving/ring-eftm`'s character space, one box per target speed `v*`, gives both `v*`
//!   values; of a finite space the grid selections give its points. Every character must lie
//!   in the space.
//! * **Mixed society** (one per placement `p = 0..K`): the focal agent, agent 0, has the
//!   character under study `c`; every other agent `j` has a character drawn from the space,
//!   agent by agent, from a generator seeded `derive(derive(seed, p), 0)` (the same for every
//!   `c`), and the episode is reset with `derive(derive(seed, p), 4)`: placement `p` is the same
//!   road and the same others for every character, so comparisons between characters are
//!   paired. Every agent acts with the checkpoint's policy (deterministic, no exploration) on its
//!   own character, except that the focal agent's policy may be *fed* another character `c'`.
//! * **Swap regret**: for every true `c` and fed `c'`, the focal agent's return under `c` when
//!   its policy is fed `c'`, over the `K` placements. The diagonal (`c' = c`) is the
//!   per-character evaluation.
//! * **Behaviour** (backends with the [`eftb_api::Behaviour`] capability): the focal agent's
//!   measures after every step it acted, averaged over the episode (on the diagonal), and the
//!   episode's ceiling: the per-step reward ceiling times the steps it acted. Headroom is
//!   ceiling − return.
//! * **eta^2** of each measure and of the return: between-character sum of squares over the
//!   total, over characters x placements, with the one-way ANOVA `F` and `p`
//!   ([`crate::stats::one_way_anova`]).
//! * **oracle − fce** at `n = 2` and `3`: `eftb eval`'s societies (the same seeds, through
//!   [`Society::evaluate`](crate::eft::think::Society::evaluate), so the numbers equal `eftb eval
//!   --method oracle|fce --groups n --seeds K --seed S` for agent 0), agent 0 thinking ahead with
//!   the exact `D`. Skipped (and said) where the environment has fewer than `n` agents.
//!
//! ## Where things are
//!
//! * [`select`]: the characters studied ([`Selection`], [`check_character`]);
//! * [`study`]: the episodes ([`run`], [`mixed_society`], [`placement_seed`], [`episodes`]);
//! * [`measures`]: the figures computed from an [`Outcome`] (eta^2, swap regret, headroom, the
//!   headline);
//! * [`write`](mod@write): the CSV tables; [`summary`]: `summary.md`.

pub mod measures;
pub mod select;
pub mod study;
pub mod summary;
pub mod write;

pub use measures::{Eta2Row, Headline, SwapRow};
pub use select::{check_character, Selection};
pub use study::{episodes, mixed_society, placement_seed, run};

use eftb_api::EnvError;

/// The agent whose character is studied.
pub const FOCAL: usize = 0;
/// `--placements` when not given.
pub const DEFAULT_PLACEMENTS: usize = 10;
/// The societies (numbers of character groups) of the oracle − fce comparison.
pub const FCE_GROUPS: [usize; 2] = [2, 3];
/// The most characters one run takes (the swap-regret matrix has their square of cells).
pub const MAX_CHARACTERS: usize = 100;
/// What the issue expects of a task where characters matter: eta^2 of the mean speed.
pub const EXPECT_ETA2_SPEED: f64 = 0.5;
/// ... the share of swap-regret rows whose own character is best by more than the interval.
pub const EXPECT_OWN_BEST: f64 = 0.8;
/// ... the headroom as a share of the ceiling.
pub const EXPECT_HEADROOM: f64 = 0.1;

/// Why a diversity run cannot start.
#[derive(Debug, thiserror::Error)]
pub enum DiversityError {
    /// A bad `--characters` value or character.
    #[error("--characters: {0}")]
    Characters(String),
    /// A bad count.
    #[error("{flag} {value}: allowed {allowed}")]
    Range {
        /// The flag, e.g. `--placements`.
        flag: &'static str,
        /// The value given, as text.
        value: String,
        /// What is allowed, e.g. `at least 1` or `1..=<horizon>`.
        allowed: String,
    },
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
}

/// What to run.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// The characters studied.
    pub characters: Vec<Vec<f32>>,
    /// `K`, the mixed societies (evaluation seeds) per character.
    pub placements: usize,
    /// Steps per episode.
    pub steps: usize,
    /// Base seed.
    pub seed: u64,
    /// The `n` of the oracle − fce comparison.
    pub fce_groups: Vec<usize>,
}

/// oracle and fce returns of agent 0 in `n`-group societies, one per placement.
#[derive(Clone, Debug, PartialEq)]
pub struct OracleFce {
    /// The society's number of character groups n.
    pub groups: usize,
    /// agent 0's return with method `oracle` (it thinks ahead with the others' true characters), one per placement.
    pub oracle: Vec<f64>,
    /// agent 0's return with method `fce` in the same societies, one per placement.
    pub fce: Vec<f64>,
}

/// Everything a run measured; the tables are functions of it.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// The environment id.
    pub env: String,
    /// The reward components' names (the characters' components).
    pub components: Vec<String>,
    /// The backend's behaviour measures (empty without the capability).
    pub measure_names: Vec<String>,
    /// The characters studied, in `Config` order (the swap matrix's rows and columns).
    pub characters: Vec<Vec<f32>>,
    /// Mixed societies per character.
    pub placements: usize,
    /// Steps per episode.
    pub steps: usize,
    /// Base seed of the societies.
    pub seed: u64,
    /// `[true][fed][placement]`: the focal agent's return under the true character.
    pub swap: Vec<Vec<Vec<f64>>>,
    /// `[character][placement][measure]`: the focal agent's per-step means, fed its own
    /// character (rows empty without the capability).
    pub measures: Vec<Vec<Vec<f64>>>,
    /// `[character][placement]`: the episode's reward ceiling, where the backend has one.
    pub ceilings: Vec<Vec<Option<f64>>>,
    /// One per n of `Config::fce_groups` that ran.
    pub oracle_fce: Vec<OracleFce>,
    /// The oracle − fce societies not run, with why.
    pub skipped: Vec<(usize, String)>,
}
