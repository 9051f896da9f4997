//! Resuming a training run (`eftb train --resume DIR`): the recorded run's flags merged into
//! the command line's, and the refusal of a state from another configuration or environment.

use anyhow::{bail, Result};
use eftb_api::EnvSpec;
use eftb_baselines::CharacterSpace;

use super::Args;
use crate::train_state::{self, RunRecord};

/// Fill the flags not given from the run recorded in `dir`, and refuse flags that disagree with
/// it, naming the flag and both values. What needs the environment (parameters, steps, space,
/// configuration) is checked by [`check_resolved`].
pub(super) fn merge_recorded(
    args: &mut Args,
    dir: &std::path::Path,
    rec: &RunRecord,
) -> Result<()> {
    let differs = |flag: &str, given: String, recorded: String| {
        anyhow::anyhow!(
            "--resume {}: {flag} {given} on the command line, but the run there has {recorded}",
            dir.display()
        )
    };
    macro_rules! same {
        ($field:ident, $flag:literal, $rec:expr) => {
            match &args.$field {
                Some(v) if *v != $rec => {
                    return Err(differs($flag, format!("{v}"), format!("{}", $rec)))
                }
                _ => args.$field = Some($rec),
            }
        };
    }
    same!(env, "--env", rec.env.clone());
    same!(algo, "--algo", rec.algo.clone());
    same!(seed, "--seed", rec.seed);
    match (args.groups, rec.groups) {
        (Some(g), r) if Some(g) != r => {
            let r = r.map_or("no --groups".to_string(), |r| r.to_string());
            return Err(differs("--groups", g.to_string(), r));
        }
        _ => args.groups = rec.groups,
    }
    match &args.out {
        Some(o) if !same_dir(o, dir) => {
            bail!(
                "--resume {}: --out {} names another folder; a resumed run continues in its own folder",
                dir.display(),
                o.display()
            )
        }
        _ => args.out = Some(dir.to_path_buf()),
    }
    // Recorded parameters first: a given KEY=VALUE replaces the recorded one, and the
    // environment check names it when it changes the scenario.
    let key = |p: &String| p.split_once('=').map(|(k, _)| k.trim().to_string());
    let given: Vec<Option<String>> = args.params.iter().map(key).collect();
    let mut params: Vec<String> = rec
        .params
        .iter()
        .filter(|p| !given.contains(&key(p)))
        .cloned()
        .collect();
    params.append(&mut args.params);
    args.params = params;
    // The recorded configuration first, then the given overrides: a given value that differs
    // from the recorded one is named by `check_resolved`.
    let mut config = vec![rec.config.to_string()];
    config.append(&mut args.config);
    args.config = config;
    if args.steps.is_none() {
        args.steps = Some(rec.steps);
    }
    if args.space.is_none() {
        args.space = rec.space.clone();
    }
    if args.episodes.is_none() && args.frames.is_none() {
        args.episodes = rec.episodes;
        args.frames = rec.frames;
    }
    if args.checkpoint_every.is_none() {
        args.checkpoint_every = Some(rec.checkpoint_every);
    }
    if args.eval_every.is_none() && rec.eval_every > 0 {
        args.eval_every = Some(rec.eval_every);
        if args.eval_episodes.is_none() && rec.eval_episodes > 0 {
            args.eval_episodes = Some(rec.eval_episodes);
        }
    }
    Ok(())
}

fn same_dir(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// After the environment and plan are resolved: the same scenario, steps, character space and
/// configuration as the recorded run, each difference named.
pub(super) fn check_resolved(
    dir: &std::path::Path,
    header: &train_state::Header,
    spec: &EnvSpec,
    record: &RunRecord,
) -> Result<()> {
    let rec = &header.run;
    let at = || format!("--resume {}", dir.display());
    header.env.check(spec, &[]).map_err(|e| {
        anyhow::anyhow!(
            "{}: the command line's --env/--param give another environment than the run there: {e}",
            at()
        )
    })?;
    if record.steps != rec.steps {
        bail!(
            "{}: --steps {} on the command line, but the run there has {}",
            at(),
            record.steps,
            rec.steps
        );
    }
    let k = spec.n_components();
    let space = |t: &Option<String>| -> Result<Option<CharacterSpace>> {
        t.as_deref()
            .map(|t| CharacterSpace::from_json(t, k).map_err(anyhow::Error::from))
            .transpose()
    };
    if space(&record.space)? != space(&rec.space)? {
        bail!(
            "{}: --space {} on the command line, but the run there has {}",
            at(),
            record.space.as_deref().unwrap_or("(none)"),
            rec.space.as_deref().unwrap_or("(none)")
        );
    }
    if record.config != rec.config {
        let (a, b) = (&record.config, &rec.config);
        let keys: Vec<String> = match (a, b) {
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                let mut k: Vec<String> = x.keys().chain(y.keys()).cloned().collect();
                k.sort();
                k.dedup();
                k.into_iter().filter(|k| x.get(k) != y.get(k)).collect()
            }
            _ => vec![],
        };
        let show = |v: &serde_json::Value| {
            keys.iter()
                .map(|k| format!("{k}={}", v.get(k).unwrap_or(&serde_json::Value::Null)))
                .collect::<Vec<_>>()
                .join(" ")
        };
        bail!(
            "{}: --config {} on the command line, but the run there has {}",
            at(),
            show(a),
            show(b)
        );
    }
    Ok(())
}
