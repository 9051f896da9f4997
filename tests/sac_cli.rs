//! `eftb train --algo sac|isac|masac` and `eftb eval --method policy` end to end: discrete MPE,
//! hybrid `toy/line`, hybrid `driving/ring`, bit-identical files on 1 and 2 threads, `--resume`
//! extending a finished run to the longer run bit for bit, and the refusals (an out-of-range or
//! unknown `--config` key named with its range).

mod common;

use std::path::Path;
use std::process::Output;

use common::cli::{eval_policy, fresh_dir, ok};

fn dir(name: &str) -> std::path::PathBuf {
    fresh_dir("sac", name)
}

/// A small, fast configuration (the defaults' shapes are exercised by the unit tests).
const SMALL: &str = r#"{"hidden":[32,32],"batch_size":16,"learning_starts":40,"update_every":2}"#;

/// `eftb train` of `algo` on `env` (seed 4) with [`SMALL`] and `extra`.
fn train(algo: &str, env: &str, extra: &[&str], out: &Path, threads: &str) -> Output {
    let mut args = vec!["--config", SMALL];
    args.extend_from_slice(extra);
    common::cli::train(algo, env, &args, out, threads)
}

/// `eval --method policy --seeds 2` of the run in `d` on `env`; the CSV's lines.
fn eval(d: &Path, env: &str, extra: &[&str]) -> Vec<String> {
    eval_policy(&d.join("checkpoint.json"), env, extra, &d.join("eval.csv"))
        .lines()
        .map(String::from)
        .collect()
}

/// The rows of `train.csv` with a header check; every loss and statistic cell is empty or finite.
fn train_rows(d: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(d.join("train.csv")).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap();
    assert!(
        head.starts_with(
            "episode,env_steps,mean_return,critic_loss,actor_loss,updates,default_return,focal_return,q_mean,alpha,alpha_discrete,log_prob,entropy_discrete,critic_grad_norm,actor_grad_norm"
        ),
        "{head}"
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    for r in &rows {
        for cell in r[3..5].iter().chain(&r[8..15]) {
            assert!(
                cell.is_empty() || cell.parse::<f32>().unwrap().is_finite(),
                "{r:?}"
            );
        }
    }
    rows
}

#[test]
fn masac_on_simple_spread_is_bit_identical_on_1_and_2_threads_and_evaluates() {
    let (a, b) = (dir("spread1"), dir("spread2"));
    let budget = ["--frames", "300"];
    ok(&train("masac", "mpe/simple_spread", &budget, &a, "1"));
    ok(&train("masac", "mpe/simple_spread", &budget, &b, "2"));
    for f in ["train.csv", "checkpoint.json"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs between 1 and 2 threads"
        );
    }
    let rows = train_rows(&a);
    // 300 frames of 25-step episodes: 12 episodes, updates once 40 joint steps are stored.
    assert_eq!(rows.len(), 12);
    assert_eq!(rows.last().unwrap()[1], "300");
    // Discrete actions only: a discrete temperature, none for the continuous part.
    let last = rows.last().unwrap();
    assert!(!last[3].is_empty() && !last[10].is_empty(), "{last:?}");
    assert_eq!(last[9], "0", "{last:?}");
    let ck: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("checkpoint.json")).unwrap()).unwrap();
    assert_eq!(ck["algo"], "masac");
    let lines = eval(&a, "mpe/simple_spread", &[]);
    assert_eq!(
        lines[0],
        "seed,agent,group,method,return,default_return,note"
    );
    assert_eq!(lines.len(), 1 + 2 * 3);
    assert!(lines[1..].iter().all(|l| l.contains(",policy,")));
}

#[test]
fn sac_and_isac_on_hybrid_tasks_train_and_evaluate() {
    for algo in ["sac", "isac"] {
        let d = dir(&format!("line_{algo}"));
        ok(&train(algo, "toy/line", &["--episodes", "6"], &d, "1"));
        let rows = train_rows(&d);
        let last = rows.last().unwrap();
        // Hybrid: both temperatures are tuned.
        assert!(
            !last[9].is_empty() && last[9] != "0" && !last[10].is_empty(),
            "{last:?}"
        );
        let lines = eval(&d, "toy/line", &[]);
        assert_eq!(lines.len(), 1 + 2 * 2, "{algo}");
    }
    // The 21-agent ring in a three-group society: every action passes the environment's checks.
    let d = dir("ring");
    let extra = [
        "--param",
        "warmup_steps=0",
        "--episodes",
        "1",
        "--steps",
        "120",
        "--groups",
        "3",
    ];
    let out = ok(&train("masac", "driving/ring", &extra, &d, "1"));
    assert!(out.contains("120 frames"), "{out}");
    let rows = train_rows(&d);
    assert_eq!(rows[0][5].parse::<usize>().unwrap(), (120 - 40) / 2 + 1);
    let lines = eval(
        &d,
        "driving/ring",
        &["--param", "warmup_steps=0", "--steps", "30"],
    );
    assert_eq!(lines.len(), 1 + 2 * 21);
}

#[test]
fn a_finished_masac_run_extends_to_the_longer_run_bit_for_bit() {
    let (long, short) = (dir("long"), dir("short"));
    let run = |out: &Path, episodes: &str, resume: bool| {
        let mut extra = vec!["--episodes", episodes, "--checkpoint-every", "2"];
        if resume {
            extra.extend(["--resume", out.to_str().unwrap()]);
        }
        ok(&train("masac", "mpe/simple_spread", &extra, out, "1"));
    };
    run(&long, "6", false);
    run(&short, "3", false);
    run(&short, "6", true);
    for f in ["train.csv", "checkpoint.json", "train_state.bin"] {
        assert!(
            std::fs::read(long.join(f)).unwrap() == std::fs::read(short.join(f)).unwrap(),
            "{f} differs between the whole run and the resumed one"
        );
    }
}

#[test]
fn bad_configs_are_refused_naming_the_key_and_range() {
    let d = dir("bad");
    for (config, key, allowed) in [
        ("tau=0", "`tau`", "(0, 1]"),
        ("tau=1.5", "`tau`", "(0, 1]"),
        ("target_entropy=inf", "`target_entropy`", "finite"),
        (
            "discrete_target_entropy_weight=1.2",
            "`discrete_target_entropy_weight`",
            "[0, 1]",
        ),
        ("alpha_init=0", "`alpha_init`", "> 0"),
        ("log_std_min=3", "`log_std_max`", "> log_std_min"),
        ("epsilon=0.5", "`epsilon`", "one of the keys"),
    ] {
        for algo in ["sac", "isac", "masac"] {
            let extra = ["--episodes", "1", "--config", config];
            let out = train(algo, "mpe/simple_spread", &extra, &d, "1");
            assert!(!out.status.success(), "{algo} {config}");
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(
                err.contains(key) && err.contains(allowed) && !err.contains("panicked"),
                "{algo} {config}: {err}"
            );
        }
    }
}
