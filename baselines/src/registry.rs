//! Every learner the harness can train, by name, as `eftb algos` lists them.
//!
//! Adding a learner: write its module (a config struct, a [`Learner`], a [`Policy`]), give it a
//! `pub fn entry() -> AlgoEntry`, and add one line to [`builtin`]. Code outside this crate (a test,
//! a plug-in) adds one at run time with [`register`].

use std::sync::RwLock;

use eftb_api::{ActionSpace, EnvSpec};
use serde_json::Value;

use crate::config::ConfigField;
use crate::learner::{Learner, LearnerError, LearnerSetup};
use crate::policy::Policy;

/// Which action spaces a learner can act on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Supports {
    pub continuous: bool,
    pub discrete: bool,
    pub hybrid: bool,
}

impl Supports {
    pub const ALL: Supports = Supports {
        continuous: true,
        discrete: true,
        hybrid: true,
    };

    /// Whether `space` is one of the supported kinds.
    pub fn accepts(&self, space: &ActionSpace) -> bool {
        match (space.continuous.is_some(), space.discrete.is_some()) {
            (true, true) => self.hybrid,
            (true, false) => self.continuous,
            (false, true) => self.discrete,
            (false, false) => false,
        }
    }

    pub fn describe(&self) -> String {
        let mut v = Vec::new();
        if self.continuous {
            v.push("continuous");
        }
        if self.discrete {
            v.push("discrete");
        }
        if self.hybrid {
            v.push("hybrid");
        }
        v.join(", ")
    }
}

/// Builds a fresh learner for an environment.
pub type NewLearner = fn(&EnvSpec, &LearnerSetup) -> Result<Box<dyn Learner>, LearnerError>;

/// Loads a policy back from a checkpoint's `policy` field.
pub type LoadPolicy = fn(&Value) -> Result<Box<dyn Policy>, LearnerError>;

/// One registered learner.
#[derive(Clone)]
pub struct AlgoEntry {
    pub name: &'static str,
    pub summary: &'static str,
    pub supports: Supports,
    /// Whether its policy takes a character (and so supports inference and future thinking).
    pub character_conditioned: bool,
    /// `off-policy` or `on-policy`.
    pub family: &'static str,
    /// Whether its critic (or mixer) is centralised (reads the global state).
    pub centralised: bool,
    /// The default configuration as JSON (an object of the config struct's fields).
    pub default_config: fn() -> Value,
    /// Help texts of the configuration keys.
    pub config_help: fn() -> Vec<(&'static str, &'static str)>,
    /// Check a full configuration (defaults with overrides): deserialise and validate it, and
    /// return its resolved form (what the checkpoint records).
    pub check_config: fn(&Value) -> Result<Value, LearnerError>,
    /// A fresh learner for an environment.
    pub new: NewLearner,
    /// A policy back from a checkpoint's `policy` field.
    pub load_policy: LoadPolicy,
}

impl std::fmt::Debug for AlgoEntry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AlgoEntry")
            .field("name", &self.name)
            .finish()
    }
}

impl AlgoEntry {
    /// The hyperparameters with their defaults and help.
    pub fn fields(&self) -> Vec<ConfigField> {
        crate::config::fields(&(self.default_config)(), &(self.config_help)())
    }

    /// Refuse an environment whose action spaces this learner cannot handle, naming the agent.
    pub fn check_env(&self, spec: &EnvSpec) -> Result<(), LearnerError> {
        for a in &spec.agents {
            if !self.supports.accepts(&a.action) {
                let has = match a.action.describe() {
                    d if d.is_empty() => "no continuous and no discrete action part".to_string(),
                    d => format!("a {d} action space"),
                };
                return Err(LearnerError::Unsupported {
                    algo: self.name.into(),
                    env: spec.id.clone(),
                    reason: format!(
                        "agent `{}` has {has}; {} supports {}",
                        a.name,
                        self.name,
                        self.supports.describe()
                    ),
                });
            }
        }
        Ok(())
    }
}

/// The learners built into this crate, in the order `eftb algos` lists them.
pub fn builtin() -> Vec<AlgoEntry> {
    vec![
        crate::td3::entry_eft(),
        crate::td3::entry_td3(),
        crate::maddpg::entry_maddpg(),
        crate::maddpg::entry_iddpg(),
        crate::mappo::entry_mappo(),
        crate::mappo::entry_ippo(),
        crate::qmix::entry_qmix(),
        crate::qmix::entry_vdn(),
        crate::qmix::entry_iql(),
    ]
}

static EXTRA: RwLock<Vec<AlgoEntry>> = RwLock::new(Vec::new());

/// Add a learner at run time (a test, a plug-in). A later registration of the same name
/// replaces the earlier one.
pub fn register(entry: AlgoEntry) {
    let mut v = EXTRA.write().unwrap_or_else(|e| e.into_inner());
    v.retain(|e| e.name != entry.name);
    v.push(entry);
}

/// Every learner: the built-in ones, then the registered ones.
pub fn algos() -> Vec<AlgoEntry> {
    let mut all = builtin();
    let extra = EXTRA.read().unwrap_or_else(|e| e.into_inner());
    for e in extra.iter() {
        all.retain(|b| b.name != e.name);
        all.push(e.clone());
    }
    all
}

/// Find a learner by name; the error lists the known ones.
pub fn find(name: &str) -> Result<AlgoEntry, LearnerError> {
    let all = algos();
    let known = all.iter().map(|e| e.name).collect::<Vec<_>>().join(", ");
    all.into_iter()
        .find(|e| e.name == name)
        .ok_or_else(|| LearnerError::Config {
            algo: "eftb".into(),
            field: "algo".into(),
            allowed: format!("one of {known}"),
            value: name.into(),
        })
}
