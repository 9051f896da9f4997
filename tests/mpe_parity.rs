//! Parity with the real mpe2 1.1.1, through the harness's replay code (the same code
//! `eftb replay` runs). Every recorded episode in `envs/mpe/tests/fixtures/` (recorded by
//! `scripts/record_mpe2_fixtures.py`) is started from its initial state, its actions replayed,
//! and every observation and default-character reward must match mpe2's to 1e-5 at every step.
//!
//! A recorded episode `<name>` is `<name>.meta.json` (`scenario`, `params` as `KEY: VALUE`
//! strings, `seed`, `state_from_seed`), `<name>.state.json` (the initial state, `set_state`
//! layout), `<name>.actions.csv` (`step,agent,discrete,a0..a4`, step `t` = the `t`-th joint action
//! from 0) and `<name>.expected.csv` (`step,agent,reward,o0,...`: step 0 the initial observation
//! with reward 0, step `t` the observation after the `t`-th joint action and its reward).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use eftb::replay::{read_actions, read_state, replay, TrajectoryRow};
use eftb_api::{Env, EnvSpec, Params};

const TOL: f32 = 1e-5;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("envs/mpe/tests/fixtures")
}

struct Fixture {
    name: String,
    meta: serde_json::Value,
}

impl Fixture {
    fn path(&self, ext: &str) -> PathBuf {
        dir().join(format!("{}.{ext}", self.name))
    }

    fn scenario(&self) -> &str {
        self.meta["scenario"].as_str().expect("meta.scenario")
    }

    fn params(&self) -> Params {
        self.meta["params"]
            .as_object()
            .expect("meta.params")
            .iter()
            .map(|(k, v)| {
                (
                    k.clone(),
                    v.as_str().expect("params are strings").to_string(),
                )
            })
            .collect()
    }

    fn build(&self) -> Box<dyn Env> {
        eftb::registry::make(self.scenario(), &self.params())
            .unwrap_or_else(|e| panic!("{}: {e}", self.name))
    }
}

fn fixtures() -> Vec<Fixture> {
    let mut names: Vec<String> = std::fs::read_dir(dir())
        .expect("fixtures folder")
        .filter_map(|e| {
            let f = e.ok()?.file_name().into_string().ok()?;
            f.strip_suffix(".meta.json").map(str::to_string)
        })
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|name| {
            let text = std::fs::read_to_string(dir().join(format!("{name}.meta.json"))).unwrap();
            let meta = serde_json::from_str(&text).unwrap();
            Fixture { name, meta }
        })
        .collect()
}

/// `(reward, observation)` of every (step, agent) in a trajectory CSV with columns `step`,
/// `agent` (name or index), `reward`, `o0..` (other columns are ignored).
fn read_trajectory(path: &Path, spec: &EnvSpec) -> Vec<Vec<(f32, Vec<f32>)>> {
    let mut rdr = csv::Reader::from_path(path).unwrap();
    let header = rdr.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name);
    let (step_c, agent_c, reward_c) = (
        col("step").unwrap(),
        col("agent").unwrap(),
        col("reward").unwrap(),
    );
    let obs_c: Vec<usize> = (0..).map_while(|k| col(&format!("o{k}"))).collect();
    let mut out: Vec<Vec<(f32, Vec<f32>)>> = Vec::new();
    for rec in rdr.records() {
        let rec = rec.unwrap();
        let step: usize = rec[step_c].parse().unwrap();
        let agent = spec
            .agents
            .iter()
            .position(|a| a.name == rec[agent_c])
            .unwrap_or_else(|| rec[agent_c].parse().unwrap());
        let dim = spec.agents[agent].observation.dim();
        let obs = obs_c[..dim]
            .iter()
            .map(|&c| rec[c].parse().unwrap())
            .collect();
        if out.len() <= step {
            out.resize(step + 1, Vec::new());
        }
        out[step].push((rec[reward_c].parse().unwrap(), obs));
        assert_eq!(
            out[step].len() - 1,
            agent,
            "{}: rows in agent order",
            path.display()
        );
    }
    out
}

/// Compare a replayed trajectory to mpe2's, returning the largest differences seen.
fn compare(
    name: &str,
    spec: &EnvSpec,
    got: &[TrajectoryRow],
    expected: &[Vec<(f32, Vec<f32>)>],
) -> (f32, f32) {
    let n = spec.n_agents();
    assert_eq!(got.len(), expected.len() * n, "{name}: rows");
    let (mut max_obs, mut max_rew) = (0.0f32, 0.0f32);
    for row in got {
        let (reward, obs) = &expected[row.step][row.agent];
        let who = &spec.agents[row.agent].name;
        let d = (row.reward - reward).abs();
        max_rew = max_rew.max(d);
        assert!(
            d <= TOL,
            "{name}: step {}, {who}: reward {} vs mpe2 {reward}",
            row.step,
            row.reward
        );
        assert_eq!(
            row.observation.len(),
            obs.len(),
            "{name}: observation dimension"
        );
        for (k, (a, b)) in row.observation.iter().zip(obs).enumerate() {
            max_obs = max_obs.max((a - b).abs());
            assert!(
                (a - b).abs() <= TOL,
                "{name}: step {}, {who}: o{k} = {a} vs mpe2 {b}",
                row.step
            );
        }
    }
    (max_obs, max_rew)
}

#[test]
fn every_fixture_matches_mpe2() {
    let all = fixtures();
    assert!(
        all.len() >= 24,
        "expected the recorded fixtures, found {}",
        all.len()
    );
    let mut covered = BTreeSet::new();
    let (mut max_obs, mut max_rew) = (0.0f32, 0.0f32);
    for f in &all {
        let mut env = f.build();
        let spec = env.spec().clone();
        covered.insert((spec.id.clone(), spec.agents[0].action.continuous.is_some()));
        let init = read_state(&f.path("state.json")).unwrap();
        let actions = read_actions(&f.path("actions.csv"), &spec).unwrap();
        assert!(actions.len() >= 25, "{}: short episode", f.name);
        let expected = read_trajectory(&f.path("expected.csv"), &spec);
        let got = replay(env.as_mut(), &init, &actions).unwrap();
        let (o, r) = compare(&f.name, &spec, &got, &expected);
        max_obs = max_obs.max(o);
        max_rew = max_rew.max(r);
        assert!(
            env.is_finished(),
            "{}: truncated after max_cycles like mpe2",
            f.name
        );
        assert!(got.iter().rev().take(spec.n_agents()).all(|r| r.truncated));
    }
    eprintln!(
        "{} fixtures: max |obs - mpe2| = {max_obs:e}, max |reward - mpe2| = {max_rew:e}",
        all.len()
    );
    assert_eq!(
        covered.len(),
        6,
        "all three scenarios in both modes: {covered:?}"
    );
}

/// `reset(seed)` draws exactly mpe2's initial state for `env.reset(seed=seed)`.
#[test]
fn reset_seed_gives_mpe2_initial_state() {
    let mut checked = 0;
    for f in fixtures() {
        if f.meta["state_from_seed"] != serde_json::Value::Bool(true) {
            continue;
        }
        let mut env = f.build();
        env.reset(f.meta["seed"].as_u64().unwrap()).unwrap();
        let init = read_state(&f.path("state.json")).unwrap();
        assert_eq!(env.state(), init, "{}: initial state from the seed", f.name);
        checked += 1;
    }
    assert!(checked >= 18, "only {checked} seeded fixtures");
}

/// The fixtures exercise what they must: spread collisions, tag hits, tag's boundary penalty
/// in its exponential part.
#[test]
fn fixtures_cover_collisions_and_boundary() {
    let (mut spread_collision, mut tag_hit, mut tag_boundary_exp) = (false, false, false);
    for f in fixtures() {
        let mut env = f.build();
        let spec = env.spec().clone();
        let init = read_state(&f.path("state.json")).unwrap();
        let actions = read_actions(&f.path("actions.csv"), &spec).unwrap();
        for row in replay(env.as_mut(), &init, &actions).unwrap() {
            let c = &row.components;
            match spec.id.as_str() {
                "mpe/simple_spread" => spread_collision |= c[1] < 0.0,
                "mpe/simple_tag" => {
                    tag_hit |= c[0] != 0.0;
                    tag_boundary_exp |= c[1] < -1.0;
                }
                _ => {}
            }
        }
    }
    assert!(spread_collision && tag_hit && tag_boundary_exp);
}

/// The `eftb replay` command itself reproduces mpe2 (one discrete and one continuous episode).
#[test]
fn eftb_replay_command_reproduces_mpe2() {
    let out_dir = std::env::temp_dir().join(format!("eftb-mpe-parity-{}", std::process::id()));
    std::fs::create_dir_all(&out_dir).unwrap();
    for name in ["tag_disc_crowded", "spread_cont_n4_lr025_crowded"] {
        let f = fixtures().into_iter().find(|f| f.name == name).unwrap();
        let out = out_dir.join(format!("{name}.csv"));
        let mut args: Vec<String> = vec!["replay".into(), "--env".into(), f.scenario().into()];
        for (k, v) in f.params() {
            args.push("--param".into());
            args.push(format!("{k}={v}"));
        }
        for (flag, p) in [
            ("--init", f.path("state.json")),
            ("--actions", f.path("actions.csv")),
            ("--out", out.clone()),
        ] {
            args.push(flag.into());
            args.push(p.display().to_string());
        }
        let status = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args(&args)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        let spec = f.build().spec().clone();
        let got = read_trajectory(&out, &spec);
        let expected = read_trajectory(&f.path("expected.csv"), &spec);
        assert_eq!(got.len(), expected.len());
        for (t, (g, e)) in got.iter().zip(&expected).enumerate() {
            // Every agent's row, none missing (a zip alone would pass a short row list).
            assert_eq!(g.len(), e.len(), "{name}: step {t}: agent rows");
            for (i, ((gr, go), (er, eo))) in g.iter().zip(e).enumerate() {
                assert_eq!(
                    go.len(),
                    eo.len(),
                    "{name}: step {t}, agent {i}: obs length"
                );
                assert!(
                    (gr - er).abs() <= TOL,
                    "{name}: step {t}, agent {i}: reward"
                );
                assert!(
                    go.iter().zip(eo).all(|(a, b)| (a - b).abs() <= TOL),
                    "{name}: step {t}, agent {i}: obs"
                );
            }
        }
    }
    std::fs::remove_dir_all(&out_dir).unwrap();
}

/// `eftb`'s random-policy rollout of simple_spread earns mpe2's random-policy return: the 95%
/// intervals overlap (mpe2: 10000 episodes, `random_policy_spread.json`).
#[test]
fn random_rollout_return_matches_mpe2() {
    let text = std::fs::read_to_string(dir().join("random_policy_spread.json")).unwrap();
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
    let (ref_mean, ref_se) = (
        reference["mean"].as_f64().unwrap(),
        reference["se"].as_f64().unwrap(),
    );
    let episodes = reference["episodes"].as_u64().unwrap() as usize;
    let run = |policy| {
        let cfg = eftb::rollout::RolloutConfig {
            policy,
            episodes,
            seed: 2024,
            character: None,
        };
        let results =
            eftb::rollout::rollout("mpe/simple_spread", &Params::new(), &cfg, &|| {}).unwrap();
        let per_episode: Vec<f64> = results
            .iter()
            .map(|r| r.returns.iter().sum::<f64>() / r.returns.len() as f64)
            .collect();
        let m = eftb::stats::mean(&per_episode);
        let se = eftb::stats::std_dev(&per_episode) / (episodes as f64).sqrt();
        let gap = (m - ref_mean).abs() / (1.96 * (se + ref_se));
        eprintln!(
            "{policy:?}: ours {m:.3} +- {:.3}, mpe2 random {ref_mean:.3} +- {:.3}",
            1.96 * se,
            1.96 * ref_se
        );
        gap
    };
    let g = run(eftb::rollout::FixedPolicy::Random);
    assert!(
        g < 1.0,
        "random-policy intervals do not overlap ({g} x the allowed gap)"
    );
    let g = run(eftb::rollout::FixedPolicy::Zero);
    assert!(g > 3.0, "the zero policy was not told apart ({g})");
}
