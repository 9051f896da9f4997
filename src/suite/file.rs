//! Suite files (TOML): the schema. Reading and validation, which name the file, line, key and
//! what is allowed before anything runs, are in `read.rs` (`Suite::load`, `Suite::parse`) and `validate.rs`.
//! `suites/README.md` documents the format.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;
use toml::Spanned;

use super::methods;

/// A bad suite file: where and what.
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    /// The TOML does not parse or does not fit the schema (an unknown key, a wrong type).
    #[error("{file}: {detail}")]
    Parse {
        /// The suite file's path as given.
        file: String,
        /// The TOML deserializer's message, trailing whitespace trimmed.
        detail: String,
    },
    /// A value parses but is not allowed (validation): the message names what is.
    #[error("{file}:{line}: `{key}`: {detail}")]
    Value {
        /// The suite file's path as given.
        file: String,
        /// 1-based line of the offending value (from its TOML span).
        line: usize,
        /// The key as the message names it, e.g. `seeds`, `eval.params`, `experiment.name`.
        key: String,
        /// What is wrong and what is allowed.
        detail: String,
    },
    /// The file could not be read.
    #[error("reading suite file {0}: {1}")]
    Read(PathBuf, std::io::Error),
}

/// The whole file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteFile {
    /// The suite's name: lower-case letters, digits, `_` and `-`; recorded in the plan and records.
    pub name: Spanned<String>,
    /// Free text for readers; no run or report reads it (empty when absent).
    #[serde(default)]
    pub description: String,
    /// The `[[experiment]]` tables, in file order.
    #[serde(rename = "experiment")]
    pub experiments: Vec<Spanned<Experiment>>,
}

/// One experiment: an environment, its learners, the EFT methods, the societies (n) and the
/// training seeds, with the training, evaluation and inference settings.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Unique within the suite (same characters as the suite name): run ids start with it, `<exp>.train.eft.s<seed>`.
    pub name: Spanned<String>,
    /// Registered environment name, e.g. `mpe/simple_spread` (`eftb envs`).
    pub env: Spanned<String>,
    /// Backend parameters, `KEY = VALUE`.
    #[serde(default)]
    pub params: Option<Spanned<toml::Table>>,
    /// Training seeds.
    pub seeds: Spanned<Vec<u64>>,
    /// Learners to train (`eft` is the multi-character policy; the others are baselines).
    pub learners: Vec<Spanned<String>>,
    /// EFT methods evaluated with the `eft` policy (proposed, fce, without, oracle), and
    /// `without:<learner>`: the focal agent acts with another listed learner's policy.
    #[serde(default)]
    pub methods: Vec<Spanned<String>>,
    /// Diversity levels n (character groups) the policies are evaluated in.
    #[serde(default = "default_groups")]
    pub groups: Spanned<Vec<u64>>,
    /// The method significance tests compare against (default `without` when evaluated).
    #[serde(default)]
    pub reference: Option<Spanned<String>>,
    /// `[experiment.train]`: how each policy trains.
    pub train: Train,
    /// `[experiment.eval]`: needed when `groups` is non-empty; None evaluates nothing.
    #[serde(default)]
    pub eval: Option<Eval>,
    /// `[experiment.infer]`: character-inference traces; None runs none.
    #[serde(default)]
    pub infer: Option<Infer>,
    /// `eftb diversity` on the `eft` policy of every training seed; its η², swap-regret
    /// diagonal share and headroom become a section of the report.
    #[serde(default)]
    pub diversity: Option<Diversity>,
    /// `[experiment.paper]`: published returns to print beside ours, `method = [one value per
    /// n of groups, in its order]` (the report's "beside the paper" table and `paper.csv`).
    #[serde(default)]
    pub paper: BTreeMap<String, Spanned<Vec<f64>>>,
}

/// `[experiment.diversity]`: the settings of `eftb diversity` (its flags of the same names).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Diversity {
    /// `corners+centre` (default), `grid:N`, or a list of characters.
    #[serde(default = "default_characters")]
    pub characters: Spanned<DiversityCharacters>,
    /// Mixed societies per character (default 10).
    #[serde(default = "default_placements")]
    pub placements: Spanned<u64>,
    /// Steps per episode (default: the environment's horizon).
    #[serde(default)]
    pub steps: Option<Spanned<u64>>,
}

/// `diversity.characters`: a selection by name or an explicit list.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum DiversityCharacters {
    /// A selection `eftb diversity --characters` names: `corners+centre` or `grid:N`.
    Named(String),
    /// Explicit characters, one list of K components each.
    List(Vec<Vec<f64>>),
}

impl DiversityCharacters {
    /// As `eftb diversity --characters` takes it inline (a list as JSON text).
    pub fn text(&self) -> String {
        match self {
            Self::Named(s) => s.clone(),
            Self::List(l) => serde_json::to_string(l).unwrap_or_default(),
        }
    }
}

/// `[experiment.train]`: the training budget, character space and learners' hyperparameters.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Train {
    /// Training episodes (default 100 unless `frames` is given).
    #[serde(default)]
    pub episodes: Option<Spanned<u64>>,
    /// Training frames (joint environment steps: one step of the whole society counts once); training stops at the end
    /// of the episode that reaches it.
    #[serde(default)]
    pub frames: Option<Spanned<u64>>,
    /// Steps per episode (default: the environment's horizon).
    #[serde(default)]
    pub steps: Option<Spanned<u64>>,
    /// Character space (as `eftb train --space`), e.g. `{ kind = "box", low = [..], high = [..] }`.
    #[serde(default)]
    pub space: Option<Spanned<toml::Table>>,
    /// Write a resumable training state every N episodes (learners that can resume: eft, td3,
    /// sac, isac, masac): an interrupted suite then continues each training run from its last
    /// one instead of from scratch. Not part of the runs' fingerprints (a resumed run equals an
    /// uninterrupted one bit for bit), so adding it to a started suite changes no run.
    #[serde(default)]
    pub checkpoint_every: Option<Spanned<u64>>,
    /// Evaluate each training run's policy every N episodes and after the last (`eftb train
    /// --eval-every`): `train_eval.csv` in the run, the report's evaluation curves. Part of
    /// the training runs' fingerprints (their outputs gain the file).
    #[serde(default)]
    pub eval_every: Option<Spanned<u64>>,
    /// Episodes of each of those evaluations (`eftb train --eval-episodes`; default 10).
    #[serde(default)]
    pub eval_episodes: Option<Spanned<u64>>,
    /// How baselines (learners without a character input) train: `"society"` (default, the
    /// paper's way, BASELINES.md): once per n and seed in the n-group society they are
    /// evaluated in; `"space"`: once per seed as the EFT policy does, every agent drawing its
    /// character from `space` each episode, then evaluated in every society.
    #[serde(default)]
    pub baselines: Option<Spanned<String>>,
    /// Hyperparameters per learner: `[experiment.train.config.td3]`.
    #[serde(default)]
    pub config: BTreeMap<String, Spanned<toml::Table>>,
}

/// `[experiment.eval]`: the evaluated societies and the settings of method `proposed`'s inference.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Eval {
    /// Evaluation societies (seeds) per run.
    pub seeds: Spanned<u64>,
    /// Steps per evaluated episode (default: the environment's horizon).
    #[serde(default)]
    pub steps: Option<Spanned<u64>>,
    /// Steps of the observation episode inference reads (method `proposed`; default 1000).
    #[serde(default = "default_observe")]
    pub observe_steps: Spanned<u64>,
    /// Inference gradient iterations (method `proposed`; default 500).
    #[serde(default = "default_iterations")]
    pub iterations: Spanned<u64>,
    /// Inference starts (method `proposed`; default 1): each box centre, then random ones.
    #[serde(default = "default_one")]
    pub restarts: Spanned<u64>,
    /// Observation-noise levels of the observation episode (method `proposed` only).
    #[serde(default = "default_noise")]
    pub noise: Spanned<Vec<f64>>,
    /// The mental simulator D: `exact` (default) or `kinematic` (driving).
    #[serde(default = "default_imagination")]
    pub imagination: Spanned<String>,
    /// Who thinks ahead: `one` (default, agent 0) or `all`.
    #[serde(default = "default_thinkers")]
    pub thinkers: Spanned<String>,
    /// How `proposed`'s inference scores discrete actions (`eftb eval --discrete-likelihood`):
    /// `auto` (default), `penalty` or `categorical`.
    #[serde(default)]
    pub discrete_likelihood: Option<Spanned<String>>,
    /// Backend parameters of the evaluated societies, over the experiment's `params` (e.g.
    /// `agents = 21` where the policies trained as one learning vehicle among humans). Training
    /// and inference keep the experiment's.
    #[serde(default)]
    pub params: Option<Spanned<toml::Table>>,
}

/// `[experiment.infer]`: inference traces of one observed agent's character.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Infer {
    /// True characters of the observed agent.
    pub characters: Spanned<Vec<Vec<f64>>>,
    /// Trajectory lengths T.
    pub steps: Spanned<Vec<u64>>,
    /// Gradient iterations L per inference run.
    pub iterations: Spanned<u64>,
    /// Observation-noise levels (default `[0.0]`).
    #[serde(default = "default_noise")]
    pub noise: Spanned<Vec<f64>>,
    /// The observed agent (default: agent 1, or 0 on a one-agent environment).
    #[serde(default)]
    pub agent: Option<Spanned<u64>>,
    /// The space inference searches (`eftb infer --space`); default the training space.
    #[serde(default)]
    pub space: Option<Spanned<toml::Table>>,
    /// The likelihood ascended (`eftb infer --likelihood`): `default` or `eiv` (errors in
    /// variables, with each run's noise level as the observation noise).
    #[serde(default)]
    pub likelihood: Option<Spanned<String>>,
    /// How discrete actions are scored (`eftb infer --discrete-likelihood`): `auto` (default),
    /// `penalty` or `categorical`.
    #[serde(default)]
    pub discrete_likelihood: Option<Spanned<String>>,
    /// The report's convergence criterion: an inference has converged at the first iteration
    /// with L1 <= this (default 5e-4, the paper's; `eftb report --converge-l1` overrides it).
    /// Read by the report only: it changes no run.
    #[serde(default)]
    pub converge_l1: Option<Spanned<f64>>,
}

fn default_groups() -> Spanned<Vec<u64>> {
    Spanned::new(0..0, vec![])
}
fn default_observe() -> Spanned<u64> {
    Spanned::new(0..0, 1000)
}
fn default_iterations() -> Spanned<u64> {
    Spanned::new(0..0, 500)
}
fn default_one() -> Spanned<u64> {
    Spanned::new(0..0, 1)
}
fn default_noise() -> Spanned<Vec<f64>> {
    Spanned::new(0..0, vec![0.0])
}
fn default_imagination() -> Spanned<String> {
    Spanned::new(0..0, "exact".into())
}
fn default_characters() -> Spanned<DiversityCharacters> {
    Spanned::new(0..0, DiversityCharacters::Named("corners+centre".into()))
}
fn default_placements() -> Spanned<u64> {
    Spanned::new(0..0, crate::diversity::DEFAULT_PLACEMENTS as u64)
}
fn default_thinkers() -> Spanned<String> {
    Spanned::new(0..0, "one".into())
}

/// A parsed and validated suite: the file's text (for the plan's fingerprint) and its content.
#[derive(Clone, Debug)]
pub struct Suite {
    /// Where it was read from.
    pub path: PathBuf,
    /// The file's full text, hashed into the plan's fingerprint.
    pub text: String,
    /// The parsed content, already validated.
    pub file: SuiteFile,
}

/// Line (1-based) of byte offset `at` in `text`.
pub fn line_of(text: &str, at: usize) -> usize {
    text[..at.min(text.len())].matches('\n').count() + 1
}

/// A TOML scalar as the text `--param` / `--config` would take.
pub fn scalar_text(v: &toml::Value) -> Option<String> {
    match v {
        toml::Value::String(s) => Some(s.clone()),
        toml::Value::Integer(i) => Some(i.to_string()),
        toml::Value::Float(f) => Some(f.to_string()),
        toml::Value::Boolean(b) => Some(b.to_string()),
        _ => None,
    }
}

impl Experiment {
    /// `KEY=VALUE` backend parameters, sorted by key.
    pub fn param_list(&self) -> Vec<(String, String)> {
        scalar_params(self.params.as_ref())
    }

    /// The evaluation runs' backend parameters: [`Experiment::param_list`] with `eval.params`
    /// over it, sorted by key.
    pub fn eval_param_list(&self) -> Vec<(String, String)> {
        let mut all: BTreeMap<String, String> = self.param_list().into_iter().collect();
        if let Some(ev) = &self.eval {
            all.extend(scalar_params(ev.params.as_ref()));
        }
        all.into_iter().collect()
    }
}

fn scalar_params(t: Option<&Spanned<toml::Table>>) -> Vec<(String, String)> {
    t.map(|t| {
        t.get_ref()
            .iter()
            .filter_map(|(k, v)| scalar_text(v).map(|s| (k.clone(), s)))
            .collect()
    })
    .unwrap_or_default()
}

/// The values of `train.baselines`.
pub const BASELINE_TRAINING: [&str; 2] = ["society", "space"];

impl Train {
    /// Whether the baselines train on the character space (`baselines = "space"`) instead of
    /// in each society.
    pub fn baselines_on_space(&self) -> bool {
        self.baselines
            .as_ref()
            .is_some_and(|b| b.get_ref() == "space")
    }
}

/// Names of the methods an experiment evaluates: its EFT methods, then its baselines.
pub fn method_names(e: &Experiment) -> Vec<String> {
    let mut out: Vec<String> = e.methods.iter().map(|m| m.get_ref().clone()).collect();
    out.extend(
        e.learners
            .iter()
            .map(|l| l.get_ref().clone())
            .filter(|l| l != methods::EFT_LEARNER),
    );
    out
}
