//! Suite files (TOML): the schema, and validation that names the file, line, key and what is
//! allowed before anything runs. `suites/README.md` documents the format.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use super::methods::{self, table_json};

/// A bad suite file: where and what.
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    #[error("{file}: {detail}")]
    Parse { file: String, detail: String },
    #[error("{file}:{line}: `{key}`: {detail}")]
    Value {
        file: String,
        line: usize,
        key: String,
        detail: String,
    },
    #[error("reading suite file {0}: {1}")]
    Read(PathBuf, std::io::Error),
}

/// The whole file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteFile {
    pub name: Spanned<String>,
    #[serde(default)]
    pub description: String,
    #[serde(rename = "experiment")]
    pub experiments: Vec<Spanned<Experiment>>,
}

/// One experiment: an environment, its learners, the EFT methods, the societies (n) and the
/// training seeds, with the training, evaluation and inference settings.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    pub name: Spanned<String>,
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
    pub train: Train,
    #[serde(default)]
    pub eval: Option<Eval>,
    #[serde(default)]
    pub infer: Option<Infer>,
    /// `eftb diversity` on the `eft` policy of every training seed; its η², swap-regret
    /// diagonal share and headroom become a section of the report.
    #[serde(default)]
    pub diversity: Option<Diversity>,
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
    Named(String),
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
    /// Write a resumable training state every N episodes (learners that can resume: eft, td3):
    /// an interrupted suite then continues each training run from its last one instead of
    /// from scratch. Not part of the runs' fingerprints (a resumed run equals an uninterrupted
    /// one bit for bit), so adding it to a started suite changes no run.
    #[serde(default)]
    pub checkpoint_every: Option<Spanned<u64>>,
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

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Eval {
    /// Evaluation societies (seeds) per run.
    pub seeds: Spanned<u64>,
    #[serde(default)]
    pub steps: Option<Spanned<u64>>,
    #[serde(default = "default_observe")]
    pub observe_steps: Spanned<u64>,
    #[serde(default = "default_iterations")]
    pub iterations: Spanned<u64>,
    #[serde(default = "default_one")]
    pub restarts: Spanned<u64>,
    /// Observation-noise levels of the observation episode (method `proposed` only).
    #[serde(default = "default_noise")]
    pub noise: Spanned<Vec<f64>>,
    #[serde(default = "default_imagination")]
    pub imagination: Spanned<String>,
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

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Infer {
    /// True characters of the observed agent.
    pub characters: Spanned<Vec<Vec<f64>>>,
    /// Trajectory lengths T.
    pub steps: Spanned<Vec<u64>>,
    pub iterations: Spanned<u64>,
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
    pub path: PathBuf,
    pub text: String,
    pub file: SuiteFile,
}

/// Line (1-based) of byte offset `at` in `text`.
pub fn line_of(text: &str, at: usize) -> usize {
    text[..at.min(text.len())].matches('\n').count() + 1
}

struct Ctx<'a> {
    file: String,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, span: Range<usize>, key: &str, detail: impl Into<String>) -> SuiteError {
        SuiteError::Value {
            file: self.file.clone(),
            line: line_of(self.text, span.start),
            key: key.to_string(),
            detail: detail.into(),
        }
    }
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

fn is_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-')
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

impl Suite {
    /// Read and validate `path`; every error names the file, the line and the key.
    pub fn load(path: &Path) -> Result<Suite, SuiteError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| SuiteError::Read(path.to_path_buf(), e))?;
        Self::parse(path, &text)
    }

    pub fn parse(path: &Path, text: &str) -> Result<Suite, SuiteError> {
        let fname = path.display().to_string();
        let file: SuiteFile = toml::from_str(text).map_err(|e| SuiteError::Parse {
            file: fname.clone(),
            detail: e.to_string().trim_end().to_string(),
        })?;
        let cx = Ctx { file: fname, text };
        validate(&cx, &file)?;
        Ok(Suite {
            path: path.to_path_buf(),
            text: text.to_string(),
            file,
        })
    }

    pub fn name(&self) -> &str {
        self.file.name.get_ref()
    }
}

fn validate(cx: &Ctx, f: &SuiteFile) -> Result<(), SuiteError> {
    if !is_name(f.name.get_ref()) {
        return Err(cx.err(
            f.name.span(),
            "name",
            "allowed: lower-case letters, digits, `_` and `-`",
        ));
    }
    if f.experiments.is_empty() {
        return Err(SuiteError::Parse {
            file: cx.file.clone(),
            detail: "no [[experiment]]: a suite needs at least one".into(),
        });
    }
    let mut names = BTreeMap::new();
    for e in &f.experiments {
        let name = e.get_ref().name.get_ref();
        if names.insert(name.clone(), ()).is_some() {
            return Err(cx.err(
                e.get_ref().name.span(),
                "experiment.name",
                format!("`{name}` is used twice; experiment names must be unique"),
            ));
        }
        validate_experiment(cx, e.get_ref())?;
    }
    Ok(())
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

fn positive(cx: &Ctx, v: &Spanned<u64>, key: &str) -> Result<(), SuiteError> {
    if *v.get_ref() == 0 {
        return Err(cx.err(v.span(), key, "must be at least 1"));
    }
    Ok(())
}

fn noise_levels(cx: &Ctx, v: &Spanned<Vec<f64>>, key: &str) -> Result<(), SuiteError> {
    if v.get_ref().is_empty() {
        return Err(cx.err(v.span(), key, "give at least one level (e.g. [0.0])"));
    }
    for x in v.get_ref() {
        if !(x.is_finite() && *x >= 0.0) {
            return Err(cx.err(v.span(), key, format!("{x}: allowed finite values >= 0")));
        }
    }
    Ok(())
}

fn validate_experiment(cx: &Ctx, e: &Experiment) -> Result<(), SuiteError> {
    if !is_name(e.name.get_ref()) {
        return Err(cx.err(
            e.name.span(),
            "experiment.name",
            "allowed: lower-case letters, digits, `_` and `-`",
        ));
    }
    // The environment and its parameters: build it once (cheap) to know its spec.
    let params: Vec<String> = e
        .param_list()
        .into_iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    if let Some(p) = &e.params {
        for (k, v) in p.get_ref() {
            if scalar_text(v).is_none() {
                return Err(cx.err(
                    p.span(),
                    &format!("params.{k}"),
                    "allowed: a string, number or boolean",
                ));
            }
        }
    }
    let ids: Vec<String> = crate::registry::scenarios()
        .iter()
        .map(|s| s.id.clone())
        .collect();
    if !ids.iter().any(|i| i == e.env.get_ref()) {
        return Err(cx.err(
            e.env.span(),
            "env",
            format!(
                "unknown environment `{}`; allowed: {}",
                e.env.get_ref(),
                ids.join(", ")
            ),
        ));
    }
    let parsed = eftb_api::parse_params(&params).map_err(|er| {
        cx.err(
            e.params.as_ref().map_or(e.env.span(), |p| p.span()),
            "params",
            er.to_string(),
        )
    })?;
    let env = crate::registry::make(e.env.get_ref(), &parsed).map_err(|er| {
        cx.err(
            e.params.as_ref().map_or(e.env.span(), |p| p.span()),
            "params",
            er.to_string(),
        )
    })?;
    let spec = env.spec().clone();
    let mut n_agents = env.n_agents();
    let declared_space = env.character_space();
    drop(env);
    // The evaluated societies' environment, where `eval.params` changes it.
    if let Some(p) = e.eval.as_ref().and_then(|ev| ev.params.as_ref()) {
        for (k, v) in p.get_ref() {
            if scalar_text(v).is_none() {
                return Err(cx.err(
                    p.span(),
                    &format!("eval.params.{k}"),
                    "allowed: a string, number or boolean",
                ));
            }
        }
        let list: Vec<String> = e
            .eval_param_list()
            .into_iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        let env = eftb_api::parse_params(&list)
            .map_err(|er| er.to_string())
            .and_then(|parsed| {
                crate::registry::make(e.env.get_ref(), &parsed).map_err(|er| er.to_string())
            })
            .map_err(|er| cx.err(p.span(), "eval.params", er))?;
        n_agents = env.n_agents();
    }

    if e.seeds.get_ref().is_empty() {
        return Err(cx.err(e.seeds.span(), "seeds", "give at least one training seed"));
    }
    let mut seen = std::collections::BTreeSet::new();
    for s in e.seeds.get_ref() {
        if !seen.insert(*s) {
            return Err(cx.err(e.seeds.span(), "seeds", format!("seed {s} is listed twice")));
        }
    }
    if e.learners.is_empty() {
        return Err(SuiteError::Value {
            file: cx.file.clone(),
            line: line_of(cx.text, e.name.span().start),
            key: "learners".into(),
            detail: format!(
                "give at least one; allowed: {}",
                methods::learners().join(", ")
            ),
        });
    }
    let mut learners = std::collections::BTreeSet::new();
    for l in &e.learners {
        methods::check_learner(l.get_ref(), &spec).map_err(|d| cx.err(l.span(), "learners", d))?;
        if !learners.insert(l.get_ref().clone()) {
            return Err(cx.err(l.span(), "learners", "listed twice"));
        }
    }
    for m in &e.methods {
        if let Some(l) = methods::without_learner(m.get_ref()) {
            if l == methods::EFT_LEARNER || !learners.contains(l) {
                return Err(cx.err(
                    m.span(),
                    "methods",
                    format!(
                        "`{}`: the focal agent's learner must be another of `learners` ({})",
                        m.get_ref(),
                        learners
                            .iter()
                            .filter(|x| *x != methods::EFT_LEARNER)
                            .cloned()
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        } else if !methods::EFT_METHODS.contains(&m.get_ref().as_str()) {
            return Err(cx.err(
                m.span(),
                "methods",
                format!(
                    "unknown method `{}`; allowed: {}, or {}<learner> (the focal agent acts \
                     with another learner's policy, not thinking ahead)",
                    m.get_ref(),
                    methods::EFT_METHODS.join(", "),
                    methods::WITHOUT_PREFIX
                ),
            ));
        }
        if !learners.contains(methods::EFT_LEARNER) {
            return Err(cx.err(
                m.span(),
                "methods",
                format!(
                    "EFT methods run the `{}` policy: add it to `learners`",
                    methods::EFT_LEARNER
                ),
            ));
        }
    }
    let evaluates = !e.methods.is_empty() || learners.iter().any(|l| l != methods::EFT_LEARNER);
    for g in e.groups.get_ref() {
        if *g == 0 || *g as usize > n_agents {
            return Err(cx.err(
                e.groups.span(),
                "groups",
                format!(
                    "n = {g}: allowed 1..={n_agents} ({} has {n_agents} agents)",
                    e.env.get_ref()
                ),
            ));
        }
    }
    if let Some(v) = &e.train.episodes {
        positive(cx, v, "train.episodes")?;
    }
    if let Some(v) = &e.train.frames {
        positive(cx, v, "train.frames")?;
    }
    if let Some(s) = &e.train.steps {
        positive(cx, s, "train.steps")?;
    }
    if let Some(s) = &e.train.checkpoint_every {
        positive(cx, s, "train.checkpoint_every")?;
    }
    if let Some(b) = &e.train.baselines {
        if !BASELINE_TRAINING.contains(&b.get_ref().as_str()) {
            return Err(cx.err(
                b.span(),
                "train.baselines",
                format!(
                    "`{}`: allowed {}",
                    b.get_ref(),
                    BASELINE_TRAINING.join(", ")
                ),
            ));
        }
    }
    if let Some(space) = &e.train.space {
        let json = table_json(space.get_ref()).to_string();
        eftb_baselines::CharacterSpace::from_json(&json, spec.n_components())
            .map_err(|er| cx.err(space.span(), "train.space", er.to_string()))?;
    }
    for (learner, table) in &e.train.config {
        if !learners.contains(learner) {
            return Err(cx.err(
                table.span(),
                &format!("train.config.{learner}"),
                format!(
                    "not a learner of this experiment; allowed: {}",
                    learners.iter().cloned().collect::<Vec<_>>().join(", ")
                ),
            ));
        }
        methods::check_config(learner, table.get_ref())
            .map_err(|d| cx.err(table.span(), &format!("train.config.{learner}"), d))?;
    }
    match (&e.eval, evaluates) {
        (Some(ev), _) => {
            if e.groups.get_ref().is_empty() {
                return Err(cx.err(
                    e.groups.span(),
                    "groups",
                    "an experiment with [experiment.eval] needs diversity levels, e.g. [1, 2]",
                ));
            }
            positive(cx, &ev.seeds, "eval.seeds")?;
            if let Some(s) = &ev.steps {
                positive(cx, s, "eval.steps")?;
            }
            positive(cx, &ev.observe_steps, "eval.observe_steps")?;
            positive(cx, &ev.iterations, "eval.iterations")?;
            positive(cx, &ev.restarts, "eval.restarts")?;
            noise_levels(cx, &ev.noise, "eval.noise")?;
            methods::check_imagination(ev.imagination.get_ref(), e.env.get_ref(), &parsed)
                .map_err(|d| cx.err(ev.imagination.span(), "eval.imagination", d))?;
            if let Some(l) = &ev.discrete_likelihood {
                crate::eft::infer::DiscreteKind::parse(l.get_ref())
                    .map_err(|er| cx.err(l.span(), "eval.discrete_likelihood", er))?;
            }
            if !["one", "all"].contains(&ev.thinkers.get_ref().as_str()) {
                return Err(cx.err(ev.thinkers.span(), "eval.thinkers", "allowed: one, all"));
            }
            if let Some(r) = &e.reference {
                let methods = method_names(e);
                if !methods.contains(r.get_ref()) {
                    return Err(cx.err(
                        r.span(),
                        "reference",
                        format!("allowed: a method evaluated here: {}", methods.join(", ")),
                    ));
                }
            }
        }
        (None, true) if !e.groups.get_ref().is_empty() => {
            return Err(cx.err(
                e.groups.span(),
                "eval",
                "groups are given but there is no [experiment.eval] table (seeds = ...)",
            ));
        }
        _ => {}
    }
    if let Some(inf) = &e.infer {
        if !learners.contains(methods::EFT_LEARNER) {
            return Err(cx.err(
                inf.iterations.span(),
                "infer",
                format!(
                    "inference runs the `{}` policy: add it to `learners`",
                    methods::EFT_LEARNER
                ),
            ));
        }
        if inf.characters.get_ref().is_empty() {
            return Err(cx.err(
                inf.characters.span(),
                "infer.characters",
                "give at least one",
            ));
        }
        let k = spec.n_components();
        for c in inf.characters.get_ref() {
            if c.len() != k || c.iter().any(|v| !v.is_finite()) {
                return Err(cx.err(
                    inf.characters.span(),
                    "infer.characters",
                    format!(
                        "{c:?}: each character has K = {k} finite components ({})",
                        spec.reward_components.join(", ")
                    ),
                ));
            }
        }
        if inf.steps.get_ref().is_empty() || inf.steps.get_ref().contains(&0) {
            return Err(cx.err(
                inf.steps.span(),
                "infer.steps",
                "give trajectory lengths >= 1",
            ));
        }
        positive(cx, &inf.iterations, "infer.iterations")?;
        noise_levels(cx, &inf.noise, "infer.noise")?;
        if let Some(l) = &inf.likelihood {
            crate::eft::infer::LikelihoodKind::parse(l.get_ref())
                .map_err(|er| cx.err(l.span(), "infer.likelihood", er))?;
        }
        if let Some(l) = &inf.discrete_likelihood {
            crate::eft::infer::DiscreteKind::parse(l.get_ref())
                .map_err(|er| cx.err(l.span(), "infer.discrete_likelihood", er))?;
        }
        if let Some(c) = &inf.converge_l1 {
            let v = *c.get_ref();
            if !(v.is_finite() && v > 0.0) {
                return Err(cx.err(
                    c.span(),
                    "infer.converge_l1",
                    format!("{v}: allowed finite values > 0 (the paper's is 5e-4)"),
                ));
            }
        }
        if let Some(space) = &inf.space {
            let json = table_json(space.get_ref()).to_string();
            eftb_baselines::CharacterSpace::from_json(&json, spec.n_components())
                .map_err(|er| cx.err(space.span(), "infer.space", er.to_string()))?;
        }
        if let Some(a) = &inf.agent {
            if *a.get_ref() as usize >= n_agents {
                return Err(cx.err(
                    a.span(),
                    "infer.agent",
                    format!("allowed 0..{}", n_agents - 1),
                ));
            }
        }
    }
    if let Some(d) = &e.diversity {
        if !learners.contains(methods::EFT_LEARNER) {
            return Err(cx.err(
                d.placements.span(),
                "diversity",
                format!(
                    "diversity studies the `{}` policy: add it to `learners`",
                    methods::EFT_LEARNER
                ),
            ));
        }
        positive(cx, &d.placements, "diversity.placements")?;
        if let Some(s) = &d.steps {
            positive(cx, s, "diversity.steps")?;
        }
        let text = d.characters.get_ref().text();
        let sel = match d.characters.get_ref() {
            DiversityCharacters::Named(n) if n.starts_with('@') => {
                Err(crate::diversity::DiversityError::Characters(
                    "files are not read from suite files: list the characters".into(),
                ))
            }
            DiversityCharacters::Named(_) => crate::diversity::Selection::parse(&text),
            DiversityCharacters::List(l) => Ok(crate::diversity::Selection::List(
                l.iter()
                    .map(|c| c.iter().map(|v| *v as f32).collect())
                    .collect(),
            )),
        };
        // The space the eft policy trains on: `train.space`, else the scenario's, else
        // [0, 1]^K (as `eftb train`).
        let k = spec.n_components();
        let space = match (&e.train.space, &declared_space) {
            (Some(sp), _) => Some(eftb_baselines::CharacterSpace::from_json(
                &table_json(sp.get_ref()).to_string(),
                k,
            )),
            (None, Some(v)) => Some(eftb_baselines::CharacterSpace::from_json(&v.to_string(), k)),
            (None, None) => Some(eftb_baselines::CharacterSpace::new_box(
                vec![0.0; k],
                vec![1.0; k],
            )),
        };
        let checked = sel.and_then(|sel| match space {
            Some(Ok(space)) => sel.characters(&space, &spec.reward_components).map(|_| ()),
            _ => Ok(()),
        });
        checked.map_err(|er| {
            cx.err(
                d.characters.span(),
                "diversity.characters",
                er.to_string()
                    .trim_start_matches("--characters: ")
                    .to_string(),
            )
        })?;
    }
    Ok(())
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
