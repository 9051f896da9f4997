//! Validation of a parsed suite file ([`validate`]): every experiment section by section
//! (environment, seeds, learners, methods, groups, `train`, `eval`, `infer`, `diversity`),
//! each error naming the file, the line and the key, with what is allowed.

use std::collections::{BTreeMap, BTreeSet};

use eftb_api::{EnvSpec, Params};

use super::checks::{is_name, noise_levels, positive, Ctx};
use super::file::{
    line_of, method_names, scalar_text, Diversity, DiversityCharacters, Experiment, Infer,
    SuiteError, SuiteFile, BASELINE_TRAINING,
};
use super::methods::{self, table_json};

/// Check the suite name, that there is an experiment, that experiment names are unique, and
/// every experiment ([`validate_experiment`]).
pub(super) fn validate(cx: &Ctx, f: &SuiteFile) -> Result<(), SuiteError> {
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

/// What validation learns of an experiment's environment by building it ([`check_env`]).
struct EnvFacts {
    /// The parsed `params`.
    parsed: Params,
    /// The environment's spec (with `params`).
    spec: EnvSpec,
    /// Agents in the evaluated societies (with `eval.params` where given).
    n_agents: usize,
    /// The character space the scenario declares, if any.
    declared_space: Option<serde_json::Value>,
}

/// Check one experiment, section by section, in the order the errors are reported.
fn validate_experiment(cx: &Ctx, e: &Experiment) -> Result<(), SuiteError> {
    if !is_name(e.name.get_ref()) {
        return Err(cx.err(
            e.name.span(),
            "experiment.name",
            "allowed: lower-case letters, digits, `_` and `-`",
        ));
    }
    let env = check_env(cx, e)?;
    check_seeds(cx, e)?;
    let learners = check_learners(cx, e, &env.spec)?;
    check_methods(cx, e, &learners)?;
    let evaluates = !e.methods.is_empty() || learners.iter().any(|l| l != methods::EFT_LEARNER);
    check_groups(cx, e, env.n_agents)?;
    check_train(cx, e, &env.spec, &learners)?;
    check_eval(cx, e, evaluates, &env.parsed)?;
    if let Some(inf) = &e.infer {
        check_infer(cx, inf, &env, &learners)?;
    }
    if let Some(d) = &e.diversity {
        check_diversity(cx, e, d, &env, &learners)?;
    }
    check_paper(cx, e)
}

/// `[experiment.paper]`: each key one of the experiment's methods, each list one finite value per
/// n of `groups`.
fn check_paper(cx: &Ctx, e: &Experiment) -> Result<(), SuiteError> {
    let names = method_names(e);
    let n = e.groups.get_ref().len();
    for (m, v) in &e.paper {
        let key = format!("experiment.paper.{m}");
        if !names.contains(m) {
            return Err(cx.err(
                v.span(),
                &key,
                format!(
                    "`{m}` is not a method of this experiment (allowed: {})",
                    names.join(", ")
                ),
            ));
        }
        if v.get_ref().len() != n {
            return Err(cx.err(
                v.span(),
                &key,
                format!(
                    "{} values: give one per n of groups ({n}, in the order of groups)",
                    v.get_ref().len()
                ),
            ));
        }
        if let Some(x) = v.get_ref().iter().find(|x| !x.is_finite()) {
            return Err(cx.err(v.span(), &key, format!("{x}: allowed finite values")));
        }
    }
    Ok(())
}

/// `env` and `params` (and `eval.params`): the environment exists and builds with them; built
/// once (cheap) to know its spec.
fn check_env(cx: &Ctx, e: &Experiment) -> Result<EnvFacts, SuiteError> {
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
    let n_agents = env.n_agents();
    let declared_space = env.character_space();
    drop(env);
    let n_agents = eval_agents(cx, e)?.unwrap_or(n_agents);
    Ok(EnvFacts {
        parsed,
        spec,
        n_agents,
        declared_space,
    })
}

/// `eval.params`: the evaluated societies' environment, where it changes it, builds; its
/// number of agents.
fn eval_agents(cx: &Ctx, e: &Experiment) -> Result<Option<usize>, SuiteError> {
    let Some(p) = e.eval.as_ref().and_then(|ev| ev.params.as_ref()) else {
        return Ok(None);
    };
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
    Ok(Some(env.n_agents()))
}

/// `seeds`: at least one, none twice.
fn check_seeds(cx: &Ctx, e: &Experiment) -> Result<(), SuiteError> {
    if e.seeds.get_ref().is_empty() {
        return Err(cx.err(e.seeds.span(), "seeds", "give at least one training seed"));
    }
    let mut seen = BTreeSet::new();
    for s in e.seeds.get_ref() {
        if !seen.insert(*s) {
            return Err(cx.err(e.seeds.span(), "seeds", format!("seed {s} is listed twice")));
        }
    }
    Ok(())
}

/// `learners`: at least one, each known and fit for the environment, none twice; the set.
fn check_learners(
    cx: &Ctx,
    e: &Experiment,
    spec: &EnvSpec,
) -> Result<BTreeSet<String>, SuiteError> {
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
    let mut learners = BTreeSet::new();
    for l in &e.learners {
        methods::check_learner(l.get_ref(), spec).map_err(|d| cx.err(l.span(), "learners", d))?;
        if !learners.insert(l.get_ref().clone()) {
            return Err(cx.err(l.span(), "learners", "listed twice"));
        }
    }
    Ok(learners)
}

/// `methods`: EFT methods (with the `eft` learner listed) or `without:<learner>` of another
/// listed learner.
fn check_methods(cx: &Ctx, e: &Experiment, learners: &BTreeSet<String>) -> Result<(), SuiteError> {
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
    Ok(())
}

/// `groups`: every `n` in `1..=n_agents`.
fn check_groups(cx: &Ctx, e: &Experiment, n_agents: usize) -> Result<(), SuiteError> {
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
    Ok(())
}

/// `[experiment.train]`: positive counts, `baselines`, `space` and each learner's `config`.
fn check_train(
    cx: &Ctx,
    e: &Experiment,
    spec: &EnvSpec,
    learners: &BTreeSet<String>,
) -> Result<(), SuiteError> {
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
    if let Some(s) = &e.train.eval_every {
        positive(cx, s, "train.eval_every")?;
    }
    if let Some(s) = &e.train.eval_episodes {
        positive(cx, s, "train.eval_episodes")?;
        if e.train.eval_every.is_none() {
            return Err(cx.err(
                s.span(),
                "train.eval_episodes",
                "used only with train.eval_every (evaluate every N episodes)",
            ));
        }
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
    Ok(())
}

/// `[experiment.eval]`: given with `groups` whenever something is evaluated (`evaluates`), its
/// counts positive, its noise levels, imagination, discrete likelihood and thinkers known, and
/// `reference` one of the methods evaluated.
fn check_eval(
    cx: &Ctx,
    e: &Experiment,
    evaluates: bool,
    parsed: &Params,
) -> Result<(), SuiteError> {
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
            methods::check_imagination(ev.imagination.get_ref(), e.env.get_ref(), parsed)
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
    Ok(())
}

/// `[experiment.infer]`: the `eft` learner listed, the characters of the environment's `K`
/// finite components, trajectory lengths, counts, noise levels, likelihoods, the convergence
/// criterion, the space and the observed agent.
fn check_infer(
    cx: &Ctx,
    inf: &Infer,
    env: &EnvFacts,
    learners: &BTreeSet<String>,
) -> Result<(), SuiteError> {
    let (spec, n_agents) = (&env.spec, env.n_agents);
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
    Ok(())
}

/// `[experiment.diversity]`: the `eft` learner listed, positive counts, and the characters a
/// selection gives inside the space the `eft` policy trains on.
fn check_diversity(
    cx: &Ctx,
    e: &Experiment,
    d: &Diversity,
    env: &EnvFacts,
    learners: &BTreeSet<String>,
) -> Result<(), SuiteError> {
    let (spec, declared_space) = (&env.spec, &env.declared_space);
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
    let space = match (&e.train.space, declared_space) {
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
    Ok(())
}
