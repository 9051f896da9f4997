//! Expansion of a suite into runs: training runs, and the evaluation and inference runs that
//! depend on them, deduplicated, with stable ids and a fingerprint of each run's configuration.
//!
//! The society rules (`BASELINES.md`): the EFT policy is trained once per training seed and
//! evaluated in every society n; a baseline that trains in a society (see
//! [`methods::trains_in_society`]) is trained once per n and seed, or, with `train.baselines =
//! "space"`, once per seed on the character space and evaluated in every society.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use super::file::{method_names, Eval, Experiment, Suite};
use super::methods::{self, table_json};

/// What a run does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Job {
    /// `eftb train` of one learner: `<exp>.train.<algo>[.n<n>].s<seed>`.
    Train {
        /// Learner name (`eftb algos`), `eft` for the EFT policy.
        algo: String,
        /// `train.episodes`; `None`: the default (100) unless `frames` is given.
        episodes: Option<u64>,
        /// `train.frames`: joint environment steps; with it training ends at the episode that reaches it.
        frames: Option<u64>,
        /// `train.steps` per episode; `None`: the environment's horizon.
        steps: Option<u64>,
        /// Character space as JSON text.
        space: Option<String>,
        /// Learner hyperparameters as JSON text.
        config: Option<String>,
        /// The society trained in (baselines that train in one), else `None`.
        groups: Option<u64>,
        /// `eftb train --checkpoint-every`: how often a resumable state is written. Left out of
        /// [`Run::canonical`] (it changes no result).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        checkpoint_every: Option<u64>,
        /// `eftb train --eval-every`: evaluations during training (`train_eval.csv`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        eval_every: Option<u64>,
        /// `eftb train --eval-episodes`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        eval_episodes: Option<u64>,
    },
    /// `eftb eval` of one method in one society n: `<exp>.eval.<method>.n<n>[.x<noise>].s<seed>`.
    Eval {
        /// An EFT method (`proposed`, ...) or a baseline learner's name.
        method: String,
        /// The society's diversity level n (character groups).
        groups: u64,
        /// Evaluation societies (`eval.seeds`), one episode each.
        seeds: u64,
        /// Steps per evaluated episode; `None`: the horizon.
        steps: Option<u64>,
        /// Steps of the observation episode; 0 unless the method is `proposed`.
        observe_steps: u64,
        /// Inference iterations; 0 unless the method is `proposed`.
        iterations: u64,
        /// Inference starts; 0 unless the method is `proposed`.
        restarts: u64,
        /// Observation-noise level (one of `eval.noise` for `proposed`, else 0).
        noise: f64,
        /// `eval.imagination`: `exact` or `kinematic`.
        imagination: String,
        /// `eval.thinkers`: `one` or `all`.
        thinkers: String,
        /// Run id of the EFT policy's training run (the society's policy).
        policy: Option<String>,
        /// Run id of the baseline's training run (for baseline methods).
        baseline: Option<String>,
        /// The society n a baseline method is evaluated in when the baseline trained on the
        /// character space (`train.baselines = "space"`); `None`: its own training society.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        society: Option<u64>,
        /// `eval.discrete_likelihood` for `proposed`; `None`: `auto`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        discrete_likelihood: Option<String>,
    },
    /// `eftb infer` of one true character: `<exp>.infer.c<i>.t<T>.x<noise>.s<seed>`.
    Infer {
        /// The observed agent's true character (K components).
        character: Vec<f64>,
        /// Index of the character in the suite's list.
        character_index: usize,
        /// Trajectory length T (one of `infer.steps`).
        steps: u64,
        /// Gradient iterations L (`infer.iterations`).
        iterations: u64,
        /// Observation-noise level (one of `infer.noise`).
        noise: f64,
        /// `infer.agent`; `None`: agent 1, or 0 on a one-agent environment.
        agent: Option<u64>,
        /// Run id of the EFT policy's training run the inference differentiates.
        policy: String,
        /// The space searched, as JSON text (`infer.space`); `None`: the training space.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        space: Option<String>,
        /// The likelihood (`infer.likelihood`); `None`: the default.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        likelihood: Option<String>,
        /// `infer.discrete_likelihood`; `None`: `auto`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        discrete_likelihood: Option<String>,
    },
    /// `eftb diversity` on the EFT policy (`[experiment.diversity]`).
    Diversity {
        /// `--characters` as text (a name, or a JSON list).
        characters: String,
        /// `diversity.placements`: mixed societies per character.
        placements: u64,
        /// Steps per episode; `None`: the environment's horizon.
        steps: Option<u64>,
        /// Run id of the EFT policy's training run.
        policy: String,
    },
}

/// One run of a suite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// Unique in the suite, `<exp>.<kind>...s<seed>`; the run's folder is `DIR/runs/<id>/`.
    pub id: String,
    /// The suite's name.
    pub suite: String,
    /// The experiment's name.
    pub experiment: String,
    /// Registered environment name.
    pub env: String,
    /// Backend parameters `KEY=VALUE`, sorted by key (evaluation runs: `eval.params` over `params`).
    pub params: Vec<(String, String)>,
    /// The training seed this run belongs to.
    pub seed: u64,
    /// What the run does, with its settings.
    pub job: Job,
    /// Runs that must finish first.
    pub deps: Vec<String>,
    /// Estimated cost in environment steps (frames), for the dry run and the progress bar.
    pub cost: u64,
}

impl Run {
    /// `train`, `eval`, `infer` or `diversity`: the tag `job` serialises with.
    pub fn kind(&self) -> &'static str {
        match self.job {
            Job::Train { .. } => "train",
            Job::Eval { .. } => "eval",
            Job::Infer { .. } => "infer",
            Job::Diversity { .. } => "diversity",
        }
    }

    /// Which shard family the run belongs to: an experiment and training seed (every dependency
    /// of a run is in its family, so a shard never waits on another).
    pub fn family(&self) -> String {
        format!("{}/s{}", self.experiment, self.seed)
    }

    /// Canonical JSON of everything that defines the run's results (not how often a training
    /// run checkpoints).
    pub fn canonical(&self) -> String {
        let mut run = self.clone();
        if let Job::Train {
            checkpoint_every, ..
        } = &mut run.job
        {
            *checkpoint_every = None;
        }
        serde_json::to_string(&run).expect("a run serialises")
    }

    /// How often this run writes a resumable training state (training runs of suites that set
    /// `train.checkpoint_every`).
    pub fn checkpoint_every(&self) -> Option<u64> {
        match self.job {
            Job::Train {
                checkpoint_every, ..
            } => checkpoint_every,
            _ => None,
        }
    }

    /// A fingerprint of [`Self::canonical`] (FNV-1a, 64 bits, hex): the run's own
    /// configuration. What decides whether a run is finished is its chained fingerprint, this
    /// one joined with its inputs' ([`fingerprints`]).
    pub fn fingerprint(&self) -> String {
        fnv1a(self.canonical().as_bytes())
    }
}

/// Every run's fingerprint chained with its inputs': a run without dependencies (a training
/// run) has its own [`Run::fingerprint`]; a run that depends on others (the checkpoint it
/// evaluates, the policy it infers with) hashes its own fingerprint with the chained
/// fingerprints of its dependencies. A changed training key therefore changes every run
/// downstream of it, and those runs count as not finished until they run again. A dependency
/// that is not in `runs` counts by its id alone.
pub fn fingerprints(runs: &[Run]) -> BTreeMap<String, String> {
    let by_id: BTreeMap<&str, &Run> = runs.iter().map(|r| (r.id.as_str(), r)).collect();
    let mut out: BTreeMap<String, String> = BTreeMap::new();
    fn visit(
        run: &Run,
        by_id: &BTreeMap<&str, &Run>,
        out: &mut BTreeMap<String, String>,
        path: &mut Vec<String>,
    ) -> String {
        if let Some(f) = out.get(&run.id) {
            return f.clone();
        }
        let own = run.fingerprint();
        let f = if run.deps.is_empty() {
            own
        } else {
            let mut text = own;
            for d in &run.deps {
                // The expansion has no cycles; one here would be a bug, not a user error.
                assert!(!path.contains(d), "dependency cycle through {d}");
                let fd = match by_id.get(d.as_str()) {
                    Some(dep) => {
                        path.push(run.id.clone());
                        let f = visit(dep, by_id, out, path);
                        path.pop();
                        f
                    }
                    None => String::new(),
                };
                text.push_str(&format!("|{d}={fd}"));
            }
            fnv1a(text.as_bytes())
        };
        out.insert(run.id.clone(), f.clone());
        f
    }
    for r in runs {
        visit(r, &by_id, &mut out, &mut Vec::new());
    }
    out
}

/// The chained fingerprints of `run`'s dependencies, by id: what `done.json` records as the
/// run's inputs.
pub fn inputs_of(run: &Run, fingerprints: &BTreeMap<String, String>) -> BTreeMap<String, String> {
    run.deps
        .iter()
        .map(|d| (d.clone(), fingerprints.get(d).cloned().unwrap_or_default()))
        .collect()
}

/// FNV-1a (64 bits) of `bytes` as 16 lower-case hex digits.
pub fn fnv1a(bytes: &[u8]) -> String {
    let h = crate::seed::fnv1a_extend(crate::seed::FNV_OFFSET, bytes);
    format!("{h:016x}")
}

/// A number as it appears in a run id: `0.05` stays `0.05`, `1` stays `1`.
pub fn num_id(x: f64) -> String {
    let s = format!("{x}");
    s.replace('-', "m")
}

/// The experiment's default horizon, for cost estimates.
fn horizon(e: &Experiment) -> u64 {
    let params: Vec<String> = e
        .param_list()
        .into_iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    eftb_api::parse_params(&params)
        .ok()
        .and_then(|p| crate::registry::make(e.env.get_ref(), &p).ok())
        .map_or(1, |env| env.spec().max_steps as u64)
}

/// Expand a validated suite into its runs, in a stable order: per experiment, training runs,
/// then evaluation runs, then inference runs.
pub fn expand(suite: &Suite) -> Vec<Run> {
    let mut runs = Vec::new();
    for e in &suite.file.experiments {
        let x = Expansion::of(suite, e.get_ref());
        x.train_runs(&mut runs);
        x.eval_runs(&mut runs);
        x.infer_runs(&mut runs);
        x.diversity_runs(&mut runs);
    }
    // Deduplicate by id (identical specs collapse; the expansion never makes two different
    // runs with one id, which the test below checks).
    let mut seen = BTreeSet::new();
    runs.retain(|r| seen.insert(r.id.clone()));
    runs
}

/// One experiment's expansion: what its runs share.
struct Expansion<'a> {
    suite: &'a Suite,
    e: &'a Experiment,
    exp: String,
    /// The environment's horizon.
    hz: u64,
    groups: Vec<u64>,
    learners: Vec<String>,
    /// Baselines train on the character space (`train.baselines = "space"`), not per society.
    on_space: bool,
    has_eft: bool,
}

impl<'a> Expansion<'a> {
    fn of(suite: &'a Suite, e: &'a Experiment) -> Self {
        let learners: Vec<String> = e.learners.iter().map(|l| l.get_ref().clone()).collect();
        Expansion {
            suite,
            e,
            exp: e.name.get_ref().clone(),
            hz: horizon(e),
            groups: e.groups.get_ref().clone(),
            has_eft: learners.iter().any(|l| l == methods::EFT_LEARNER),
            learners,
            on_space: e.train.baselines_on_space(),
        }
    }

    /// A run of this experiment.
    fn base(&self, seed: u64, id: String, job: Job, deps: Vec<String>, cost: u64) -> Run {
        Run {
            id,
            suite: self.suite.name().to_string(),
            experiment: self.exp.clone(),
            env: self.e.env.get_ref().clone(),
            params: self.e.param_list(),
            seed,
            job,
            deps,
            cost,
        }
    }

    /// The id of `algo`'s training run (per society `n` where it trains in one).
    fn train_id(&self, algo: &str, n: Option<u64>, seed: u64) -> String {
        let exp = &self.exp;
        match n {
            Some(n) => format!("{exp}.train.{algo}.n{n}.s{seed}"),
            None => format!("{exp}.train.{algo}.s{seed}"),
        }
    }

    /// The id of the EFT policy's training run.
    fn eft_id(&self, seed: u64) -> String {
        self.train_id(methods::EFT_LEARNER, None, seed)
    }

    /// Whether `algo` trains once per society.
    fn in_society(&self, algo: &str) -> bool {
        methods::trains_in_society(algo) && !self.on_space
    }

    /// The training runs: every learner per seed, a society-trained baseline per n too.
    fn train_runs(&self, runs: &mut Vec<Run>) {
        let (e, hz) = (self.e, self.hz);
        let space = e
            .train
            .space
            .as_ref()
            .map(|s| table_json(s.get_ref()).to_string());
        let train_steps = e.train.steps.as_ref().map(|s| *s.get_ref());
        let episodes = e.train.episodes.as_ref().map(|v| *v.get_ref());
        let frames = e.train.frames.as_ref().map(|v| *v.get_ref());
        let checkpoint_every = e.train.checkpoint_every.as_ref().map(|v| *v.get_ref());
        let eval_every = e.train.eval_every.as_ref().map(|v| *v.get_ref());
        let eval_episodes = e.train.eval_episodes.as_ref().map(|v| *v.get_ref());
        let train_cost = match (episodes, frames) {
            (_, Some(f)) => f,
            (ep, None) => {
                ep.unwrap_or(methods::DEFAULT_EPISODES) * train_steps.unwrap_or(hz).min(hz)
            }
        };
        for &seed in e.seeds.get_ref() {
            for algo in &self.learners {
                let config = e
                    .train
                    .config
                    .get(algo)
                    // Checked when the file was read (`methods::check_config`).
                    .map(|t| {
                        methods::config_json(algo, t.get_ref())
                            .unwrap_or_else(|_| table_json(t.get_ref()).to_string())
                    });
                let per_society = algo != methods::EFT_LEARNER && self.in_society(algo);
                let societies: Vec<Option<u64>> = if per_society {
                    self.groups.iter().map(|&n| Some(n)).collect()
                } else {
                    vec![None]
                };
                for n in societies {
                    let job = Job::Train {
                        algo: algo.clone(),
                        episodes,
                        frames,
                        steps: train_steps,
                        space: space.clone(),
                        config: config.clone(),
                        groups: n,
                        checkpoint_every,
                        eval_every,
                        eval_episodes,
                    };
                    let id = self.train_id(algo, n, seed);
                    runs.push(self.base(seed, id, job, vec![], train_cost));
                }
            }
        }
    }

    /// The evaluation runs: per seed, n and method (`proposed` per noise level too).
    fn eval_runs(&self, runs: &mut Vec<Run>) {
        let Some(ev) = &self.e.eval else {
            return;
        };
        for &seed in self.e.seeds.get_ref() {
            for &n in &self.groups {
                for method in method_names(self.e) {
                    // Observation noise only changes what `proposed` infers from.
                    let noises: Vec<f64> = if method == "proposed" {
                        ev.noise.get_ref().clone()
                    } else {
                        vec![0.0]
                    };
                    for noise in noises {
                        runs.push(self.eval_run(ev, seed, n, &method, noise));
                    }
                }
            }
        }
    }

    /// One evaluation run.
    fn eval_run(&self, ev: &Eval, seed: u64, n: u64, method: &str, noise: f64) -> Run {
        let (exp, hz) = (&self.exp, self.hz);
        let steps = ev.steps.as_ref().map(|s| *s.get_ref());
        let ep = steps.unwrap_or(hz).min(hz);
        let is_eft = methods::runs_eft_society(method);
        // The learner whose training run the method needs: a baseline's own, or the focal
        // agent's of `without:<learner>`.
        let learner = methods::without_learner(method)
            .map(str::to_string)
            .or_else(|| (!is_eft).then(|| method.to_string()));
        let infers = method == "proposed";
        let mut deps = Vec::new();
        let policy = (is_eft || methods::baseline_eval_needs_policy())
            .then(|| self.eft_id(seed))
            .filter(|_| self.has_eft);
        deps.extend(policy.clone());
        let baseline = learner
            .as_deref()
            .map(|l| self.train_id(l, self.in_society(l).then_some(n), seed));
        deps.extend(baseline.clone());
        let id = if infers {
            format!("{exp}.eval.{method}.n{n}.x{}.s{seed}", num_id(noise))
        } else {
            format!("{exp}.eval.{}.n{n}.s{seed}", methods::method_id(method))
        };
        let seeds = *ev.seeds.get_ref();
        let observe = if infers {
            *ev.observe_steps.get_ref()
        } else {
            0
        };
        // Inference settings only matter to `proposed`: 0 elsewhere, so that changing them
        // does not change the other runs.
        let only = |v: u64| if infers { v } else { 0 };
        let job = Job::Eval {
            method: method.to_string(),
            groups: n,
            seeds,
            steps,
            observe_steps: only(*ev.observe_steps.get_ref()),
            iterations: only(*ev.iterations.get_ref()),
            restarts: only(*ev.restarts.get_ref()),
            noise,
            imagination: ev.imagination.get_ref().clone(),
            thinkers: ev.thinkers.get_ref().clone(),
            policy,
            baseline,
            society: (self.on_space && !is_eft).then_some(n),
            discrete_likelihood: ev
                .discrete_likelihood
                .as_ref()
                .map(|l| l.get_ref().clone())
                .filter(|l| infers && l != "auto"),
        };
        let mut run = self.base(seed, id, job, deps, seeds * (ep + observe));
        run.params = self.e.eval_param_list();
        run
    }

    /// The inference runs: per seed, character, T and noise level.
    fn infer_runs(&self, runs: &mut Vec<Run>) {
        let Some(inf) = &self.e.infer else {
            return;
        };
        let exp = &self.exp;
        for &seed in self.e.seeds.get_ref() {
            for (ci, c) in inf.characters.get_ref().iter().enumerate() {
                for &t in inf.steps.get_ref() {
                    for &noise in inf.noise.get_ref() {
                        let id = format!("{exp}.infer.c{ci}.t{t}.x{}.s{seed}", num_id(noise));
                        let job = Job::Infer {
                            character: c.clone(),
                            character_index: ci,
                            steps: t,
                            iterations: *inf.iterations.get_ref(),
                            noise,
                            agent: inf.agent.as_ref().map(|a| *a.get_ref()),
                            policy: self.eft_id(seed),
                            space: inf
                                .space
                                .as_ref()
                                .map(|s| table_json(s.get_ref()).to_string()),
                            likelihood: inf
                                .likelihood
                                .as_ref()
                                .map(|l| l.get_ref().clone())
                                .filter(|l| l != "default"),
                            discrete_likelihood: inf
                                .discrete_likelihood
                                .as_ref()
                                .map(|l| l.get_ref().clone())
                                .filter(|l| l != "auto"),
                        };
                        runs.push(self.base(seed, id, job, vec![self.eft_id(seed)], t));
                    }
                }
            }
        }
    }

    /// The diversity runs: one per seed, in the evaluated societies (`eval.params`).
    fn diversity_runs(&self, runs: &mut Vec<Run>) {
        let Some(d) = &self.e.diversity else {
            return;
        };
        let steps = d.steps.as_ref().map(|s| *s.get_ref());
        let placements = *d.placements.get_ref();
        // About 81 + 4 episodes per placement (9 characters), for the estimate.
        let cost = placements * steps.unwrap_or(self.hz).min(self.hz) * 85;
        for &seed in self.e.seeds.get_ref() {
            let job = Job::Diversity {
                characters: d.characters.get_ref().text(),
                placements,
                steps,
                policy: self.eft_id(seed),
            };
            let id = format!("{}.diversity.s{seed}", self.exp);
            let mut run = self.base(seed, id, job, vec![self.eft_id(seed)], cost);
            run.params = self.e.eval_param_list();
            runs.push(run);
        }
    }
}

/// The files a finished run of this kind leaves in its folder.
pub fn outputs(job: &Job) -> &'static [&'static str] {
    match job {
        Job::Train { .. } => &["checkpoint.json", "train.csv"],
        Job::Eval { .. } => &["eval.csv"],
        Job::Infer { .. } => &["infer.csv"],
        Job::Diversity { .. } => &["eta2.csv", "swap_regret.csv", "headroom.csv", "summary.md"],
    }
}
