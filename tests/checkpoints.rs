//! Every backend's checkpoint round-trips: train briefly through `eftb train`, load the
//! checkpoint in `eftb eval` (and `eftb infer` for the multi-character policy), on every Rust
//! backend, including MPE (infinite observation bounds) and the two-team MPE scenarios (one
//! network per team). Version-1 checkpoints from before the learner registry still load.

mod common;

use std::path::PathBuf;
use std::process::Output;

fn eftb(args: &[&str]) -> Output {
    common::run(args, None, None)
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("eftb-ck-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Train `algo` on `env` briefly, then evaluate its policy; returns the eval CSV.
fn round_trip(env: &str, params: &[&str], algo: &str, steps: &str) -> String {
    let dir = tmp_dir(&format!("ck_{}_{algo}", env.replace('/', "_")));
    let d = dir.to_str().unwrap();
    let mut args = vec![
        "train",
        "--env",
        env,
        "--algo",
        algo,
        "--episodes",
        "3",
        "--steps",
        steps,
        "--seed",
        "1",
        "--out",
        d,
        "--config",
        "learning_starts=16",
        "--config",
        "batch_size=8",
        "--config",
        "hidden=16,16",
    ];
    for p in params {
        args.extend(["--param", p]);
    }
    ok(&eftb(&args));
    let ck = dir.join("checkpoint.json");
    let csv = dir.join("eval.csv");
    let mut args = vec![
        "eval",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--env",
        env,
        "--method",
        "policy",
        "--seeds",
        "2",
        "--steps",
        steps,
        "--out",
        csv.to_str().unwrap(),
    ];
    for p in params {
        args.extend(["--param", p]);
    }
    let stdout = ok(&eftb(&args));
    assert!(stdout.contains(&format!("algo {algo}")), "{stdout}");
    if algo == "eft" {
        let inf = dir.join("infer.csv");
        let mut args = vec![
            "infer",
            "--checkpoint",
            ck.to_str().unwrap(),
            "--env",
            env,
            "--steps",
            "10",
            "--iterations",
            "3",
            "--seed",
            "0",
            "--out",
            inf.to_str().unwrap(),
        ];
        let k = std::fs::read_to_string(&ck).unwrap();
        let v: serde_json::Value = serde_json::from_str(&k).unwrap();
        let kk = v["env"]["reward_components"].as_array().unwrap().len();
        let c = vec!["0.5"; kk].join(",");
        args.extend(["--character", &c]);
        for p in params {
            args.extend(["--param", p]);
        }
        ok(&eftb(&args));
        assert_eq!(std::fs::read_to_string(inf).unwrap().lines().count(), 4);
    }
    let text = std::fs::read_to_string(csv).unwrap();
    let _ = std::fs::remove_dir_all(dir);
    text
}

#[test]
fn every_backend_round_trips_for_both_td3_learners() {
    for (env, params, steps) in [
        ("toy/line", vec![], "10"),
        ("mpe/simple_spread", vec![], "10"),
        ("mpe/simple_spread", vec!["continuous_actions=true"], "10"),
        ("mpe/simple_adversary", vec![], "10"),
        ("mpe/simple_tag", vec![], "10"),
        ("driving/ring", vec![], "20"),
    ] {
        for algo in ["eft", "td3"] {
            let csv = round_trip(env, &params, algo, steps);
            let n_agents = csv.lines().count() - 1;
            assert!(n_agents >= 2 * 2, "{env} {algo}: {csv}");
            assert!(csv.starts_with("seed,agent,group,method,return,default_return,note\n"));
        }
    }
}

#[test]
fn two_teams_get_two_networks() {
    let dir = tmp_dir("ck_teams");
    let d = dir.to_str().unwrap();
    ok(&eftb(&[
        "train",
        "--env",
        "mpe/simple_tag",
        "--algo",
        "td3",
        "--episodes",
        "1",
        "--steps",
        "5",
        "--seed",
        "0",
        "--out",
        d,
    ]));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("checkpoint.json")).unwrap())
            .unwrap();
    let teams = v["policy"]["teams"].as_array().unwrap();
    assert_eq!(teams.len(), 2, "adversaries and good agents");
    assert_ne!(teams[0]["obs_dim"], teams[1]["obs_dim"]);
    // Plain TD3 trains on each agent's default character (the original rewards): the
    // adversary's is not the [0, 1]^K draw of the multi-character policy.
    assert_eq!(v["characters"]["kind"], "default");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn version_1_checkpoints_still_load_and_evaluate() {
    let ck = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/results/driving/eft_seed0/checkpoint.json"
    );
    let text = std::fs::read_to_string(ck).unwrap();
    assert!(
        text.contains("\"version\":1"),
        "the committed file is a v1 checkpoint"
    );
    let loaded = eftb::checkpoint::Checkpoint::load(std::path::Path::new(ck)).unwrap();
    assert_eq!(loaded.version, 2);
    assert_eq!(loaded.algo, "eft");
    let p = loaded.load_policy().unwrap();
    assert_eq!(p.n_agents(), 21);
    assert_eq!(p.character_dim(), 3);
    // The converted policy acts exactly like the v1 actor: same weights, same forward pass.
    let v1: serde_json::Value = serde_json::from_str(&text).unwrap();
    let actor: eftb_baselines::Mlp = serde_json::from_value(v1["policy"]["actor"].clone()).unwrap();
    let obs = [0.1f32; 14];
    let c = [0.5f32, 0.2, 0.9];
    let x: Vec<f32> = obs.iter().chain(&c).copied().collect();
    let raw = actor.forward(&x, 1, &mut Default::default()).to_vec();
    let a = p.act(3, &obs, &c, None, &mut Default::default());
    let expect = -3.0 + (raw[0].clamp(-1.0, 1.0) + 1.0) * 0.5 * 6.0;
    assert!((a.continuous[0] - expect).abs() < 1e-5, "{a:?} vs {expect}");
    // And it still evaluates through the command.
    let out = tmp_dir("ck_v1").join("e.csv");
    ok(&eftb(&[
        "eval",
        "--checkpoint",
        ck,
        "--env",
        "driving/ring",
        "--method",
        "fce",
        "--groups",
        "2",
        "--seeds",
        "1",
        "--steps",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]));
}

#[test]
fn rollout_character_flag_works_on_every_kind_of_backend() {
    // `--character` used to panic inside clap; negative values need no `=`.
    for (env, c) in [
        ("driving/ring", "1,0.3,0.3"),
        ("mpe/simple_spread", "-0.5,1"),
        ("toy/line", "1,-0.2"),
    ] {
        let out = eftb(&[
            "rollout",
            "--env",
            env,
            "--episodes",
            "1",
            "--character",
            c,
            "--seed",
            "0",
        ]);
        ok(&out);
    }
    let out = eftb(&[
        "rollout",
        "--env",
        "toy/line",
        "--episodes",
        "1",
        "--character",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("one per reward component"));
}

#[test]
fn algos_lists_every_learner_with_spaces_and_defaults() {
    let out = ok(&eftb(&["algos"]));
    for needle in [
        "eft",
        "td3",
        "continuous, discrete, hybrid",
        "actor_lr = 0.0005",
        "batch_size = 128",
    ] {
        assert!(out.contains(needle), "missing {needle}: {out}");
    }
    let out = eftb(&["algos", "nosuch"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("known: eft, td3"));
}

#[test]
fn bad_configs_and_budgets_are_refused_before_anything_is_written() {
    let dir = tmp_dir("ck_bad");
    let d = dir.to_str().unwrap();
    let base = ["train", "--env", "toy/line", "--seed", "0", "--out", d];
    for (extra, needle) in [
        (
            vec!["--algo", "td3", "--config", "nosuch=1"],
            "one of the keys",
        ),
        (vec!["--algo", "td3", "--config", "tau=2"], "(0, 1]"),
        (
            vec!["--algo", "td3", "--config", "batch_size=x"],
            "an integer",
        ),
        (vec!["--algo", "td3", "--config", "{\"tau\": 0}"], "tau"),
        (vec!["--algo", "nosuch"], "one of eft, td3"),
        (
            vec!["--algo", "td3", "--episodes", "2", "--frames", "10"],
            "one budget",
        ),
        (
            vec!["--algo", "td3", "--groups", "3"],
            "--groups 3: allowed 1..=2",
        ),
        (vec!["--algo", "td3", "--relabel", "0.5"], "relabel"),
    ] {
        let mut args: Vec<&str> = base.to_vec();
        args.extend(extra);
        let out = eftb(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(
            !dir.join("checkpoint.json").exists(),
            "{args:?} wrote a checkpoint"
        );
    }
}

#[test]
fn frames_budget_and_groups_society() {
    let dir = tmp_dir("ck_frames");
    let d = dir.to_str().unwrap();
    ok(&eftb(&[
        "train", "--env", "toy/line", "--algo", "td3", "--frames", "60", "--seed", "2", "--out", d,
        "--groups", "2", "--param", "n=4",
    ]));
    let csv = std::fs::read_to_string(dir.join("train.csv")).unwrap();
    // 25-step episodes: the episode that reaches 60 frames is the third.
    assert_eq!(csv.lines().count(), 1 + 3, "{csv}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("checkpoint.json")).unwrap())
            .unwrap();
    assert_eq!(v["society"]["groups"], 2);
    assert_eq!(v["society"]["group_of"], serde_json::json!([0, 0, 1, 1]));
    // eval --method policy without --groups evaluates in that society (the group column).
    let e = dir.join("e.csv");
    ok(&eftb(&[
        "eval",
        "--checkpoint",
        dir.join("checkpoint.json").to_str().unwrap(),
        "--env",
        "toy/line",
        "--param",
        "n=4",
        "--method",
        "policy",
        "--seeds",
        "2",
        "--out",
        e.to_str().unwrap(),
    ]));
    let text = std::fs::read_to_string(e).unwrap();
    let groups: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap())
        .collect();
    assert_eq!(groups, ["0", "0", "1", "1", "0", "0", "1", "1"]);
    let _ = std::fs::remove_dir_all(dir);
}

/// Every learner of the registry, trained briefly in process and written as a checkpoint,
/// loads back into a policy that acts exactly as the one in memory: the same deterministic
/// action, the same exploring action from the same generator, on observations of real
/// episodes, for every agent.
#[test]
fn every_learners_loaded_checkpoint_acts_like_the_policy_in_memory() {
    use eftb_baselines::learner::{self, Budget, Progress, TrainContext};
    use eftb_baselines::{registry, Characters, LearnerSetup, Scratch};
    use rand::SeedableRng;

    let envs: Vec<(&str, Box<dyn eftb_api::Env>)> = ["mpe/simple_spread", "toy/line"]
        .into_iter()
        .map(|id| (id, eftb::registry::make(id, &Default::default()).unwrap()))
        .collect();
    let mut checked = Vec::new();
    for entry in registry::algos() {
        let Some((id, env)) = envs.iter().find(|(_, e)| entry.check_env(e.spec()).is_ok()) else {
            panic!("{}: neither toy/line nor mpe/simple_spread", entry.name);
        };
        let mut env = env.fork();
        let spec = env.spec().clone();
        let space = entry.character_conditioned.then(|| {
            let k = spec.n_components();
            eftb_baselines::CharacterSpace::new_box(vec![0.0; k], vec![1.0; k]).unwrap()
        });
        let setup = LearnerSetup {
            config: (entry.default_config)(),
            seed: 3,
            characters: Characters::Default,
            space: space.clone(),
        };
        let mut l = (entry.new)(&spec, &setup).unwrap();
        let ctx = TrainContext {
            seed: 3,
            max_steps: 25,
            characters: Characters::Default,
        };
        let budget = Budget {
            episodes: Some(6),
            frames: None,
        };
        learner::train(l.as_mut(), env.as_mut(), &ctx, budget, &mut |_, _| {
            Ok(Progress::Continue)
        })
        .unwrap();
        let ck = eftb::checkpoint::Checkpoint::of_learner(
            l.as_ref(),
            &spec,
            setup.config.clone(),
            3,
            Characters::Default,
            space,
            None,
        );
        let text = ck.to_json();
        let loaded = eftb::checkpoint::Checkpoint::from_json(&text, "memory")
            .unwrap()
            .load_policy()
            .unwrap();
        let mine = l.policy();
        // Observations of an episode under random actions.
        env.reset(9).unwrap();
        let mut obs = vec![0f32; spec.agents[0].observation.dim()];
        let (mut s1, mut s2) = (Scratch::default(), Scratch::default());
        for step in 0..20 {
            let mut actions = Vec::new();
            for i in 0..env.n_agents() {
                obs.resize(spec.agents[i].observation.dim(), 0.0);
                env.observe(i, &mut obs);
                let c = vec![0.5f32; mine.character_dim()];
                let a = mine.act(i, &obs, &c, None, &mut s1);
                assert_eq!(
                    a,
                    loaded.act(i, &obs, &c, None, &mut s2),
                    "{} on {id}: agent {i} step {step}",
                    entry.name
                );
                let (mut r1, mut r2) = (
                    rand_chacha::ChaCha8Rng::seed_from_u64(step),
                    rand_chacha::ChaCha8Rng::seed_from_u64(step),
                );
                let x = mine.act(i, &obs, &c, Some(&mut r1), &mut s1);
                assert_eq!(
                    x,
                    loaded.act(i, &obs, &c, Some(&mut r2), &mut s2),
                    "{} on {id}: exploring, agent {i} step {step}",
                    entry.name
                );
                actions.push(x);
            }
            env.step(&actions).unwrap();
            if env.is_finished() {
                env.reset(10 + step).unwrap();
            }
        }
        checked.push(entry.name);
    }
    assert!(checked.len() >= 9, "{checked:?}");
    for must in ["maddpg", "mappo", "qmix", "td3", "eft"] {
        assert!(checked.contains(&must), "{checked:?}");
    }
}
