//! Every learner the harness can train, by name, as `eftb algos` lists them.
//!
//! Adding a learner: write its module (a config struct, a [`Learner`](crate::Learner), a
//! [`Policy`](crate::Policy)), give it a `pub fn entry() -> AlgoEntry`, and add one line to
//! [`builtin`]. The entry types ([`AlgoEntry`], [`Supports`]) live beside the traits in
//! [`crate::learner`] (re-exported here): the learners name them there and never this module. Code outside this crate (a test,
//! a plug-in) adds one at run time with [`register`].

use std::sync::RwLock;

use crate::learner::LearnerError;
pub use crate::learner::{AlgoEntry, LoadPolicy, NewLearner, Supports, UpgradeV1, V1Parts};

/// The learners built into this crate, in the order `eftb algos` lists them.
pub fn builtin() -> Vec<AlgoEntry> {
    vec![
        crate::td3::entry_eft(),
        crate::td3::entry_td3(),
        crate::maddpg::entry_maddpg(),
        crate::maddpg::entry_iddpg(),
        crate::sac::entry_sac(),
        crate::sac::entry_isac(),
        crate::sac::entry_masac(),
        crate::mappo::entry_mappo(),
        crate::mappo::entry_ippo(),
        crate::qmix::entry_qmix(),
        crate::qmix::entry_vdn(),
        crate::qmix::entry_iql(),
        crate::liam::entry(),
        crate::tom2c::entry(),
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
