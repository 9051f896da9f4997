//! `eftb train --algo maddpg|iddpg` and `eftb eval --method policy` end to end: MPE in both action
//! modes and with two teams, hybrid actions on `driving/ring`, bit-identical files on 1 and 2
//! threads, and the errors (unknown `--config` key, an exploding loss keeping the last good
//! checkpoint).

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

fn eftb(args: &[&str], threads: &str) -> Output {
    common::run(args, Some(threads), None)
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("eftb_maddpg_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A small, fast configuration (the defaults' shapes are exercised by the unit tests).
const SMALL: &str = r#"{"hidden":[32,32],"batch_size":16,"learning_starts":40,"update_every":2}"#;

fn train(
    algo: &str,
    env: &str,
    params: &[&str],
    extra: &[&str],
    out: &Path,
    threads: &str,
) -> Output {
    let mut args = vec!["train", "--algo", algo, "--env", env];
    for p in params {
        args.extend(["--param", p]);
    }
    args.extend([
        "--seed",
        "2",
        "--out",
        out.to_str().unwrap(),
        "--config",
        SMALL,
    ]);
    args.extend_from_slice(extra);
    eftb(&args, threads)
}

/// Evaluate a checkpoint with `--method policy`; returns the CSV's lines.
fn eval(ck: &Path, env: &str, params: &[&str], extra: &[&str], out: &Path) -> Vec<String> {
    let mut args = vec!["eval", "--checkpoint", ck.to_str().unwrap(), "--env", env];
    for p in params {
        args.extend(["--param", p]);
    }
    args.extend([
        "--method",
        "policy",
        "--seeds",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    args.extend_from_slice(extra);
    ok(&eftb(&args, "1"));
    std::fs::read_to_string(out)
        .unwrap()
        .lines()
        .map(String::from)
        .collect()
}

/// The rows of `train.csv` with a header check; every loss cell is empty or finite.
fn train_rows(d: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(d.join("train.csv")).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap();
    assert!(
        head.starts_with(
            "episode,env_steps,mean_return,critic_loss,actor_loss,updates,default_return,focal_return,reg_loss,q_mean,critic_grad_norm,actor_grad_norm"
        ),
        "{head}"
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    for r in &rows {
        for cell in &r[3..5] {
            assert!(
                cell.is_empty() || cell.parse::<f32>().unwrap().is_finite(),
                "{r:?}"
            );
        }
    }
    rows
}

#[test]
fn maddpg_on_simple_spread_is_bit_identical_on_1_and_2_threads_and_evaluates() {
    let (a, b) = (dir("spread1"), dir("spread2"));
    let budget = ["--frames", "300"];
    ok(&train("maddpg", "mpe/simple_spread", &[], &budget, &a, "1"));
    ok(&train("maddpg", "mpe/simple_spread", &[], &budget, &b, "2"));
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
    assert!(rows.iter().any(|r| !r[3].is_empty()));
    let lines = eval(
        &a.join("checkpoint.json"),
        "mpe/simple_spread",
        &[],
        &[],
        &a.join("eval.csv"),
    );
    assert_eq!(
        lines[0],
        "seed,agent,group,method,return,default_return,note"
    );
    assert_eq!(lines.len(), 1 + 3 * 3);
    assert!(lines[1..].iter().all(|l| l.contains(",policy,")));
}

#[test]
fn continuous_mpe_and_two_team_iddpg_train_and_evaluate() {
    let d = dir("cont");
    let p = ["continuous_actions=true"];
    ok(&train(
        "maddpg",
        "mpe/simple_spread",
        &p,
        &["--episodes", "4"],
        &d,
        "1",
    ));
    assert!(train_rows(&d).iter().any(|r| !r[4].is_empty()));
    let lines = eval(
        &d.join("checkpoint.json"),
        "mpe/simple_spread",
        &p,
        &[],
        &d.join("e.csv"),
    );
    assert_eq!(lines.len(), 10);
    // simple_tag: adversaries and good agents are two teams of different shapes.
    let t = dir("tag");
    ok(&train(
        "iddpg",
        "mpe/simple_tag",
        &[],
        &["--episodes", "3"],
        &t,
        "1",
    ));
    let ck = std::fs::read_to_string(t.join("checkpoint.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&ck).unwrap();
    assert_eq!(v["algo"], "iddpg");
    let lines = eval(
        &t.join("checkpoint.json"),
        "mpe/simple_tag",
        &[],
        &[],
        &t.join("e.csv"),
    );
    assert_eq!(lines.len(), 1 + 3 * 4);
}

#[test]
fn hybrid_actions_on_driving_ring_in_a_three_group_society() {
    let d = dir("ring");
    // 300 steps of the 21-agent ring: every action passes the environment's checks (a wrong
    // one would stop the run with an error), and every update's losses are finite.
    let extra = ["--episodes", "1", "--steps", "300", "--groups", "3"];
    let out = ok(&train(
        "maddpg",
        "driving/ring",
        &["warmup_steps=0"],
        &extra,
        &d,
        "1",
    ));
    assert!(out.contains("300 frames"), "{out}");
    let rows = train_rows(&d);
    assert_eq!(rows.len(), 1);
    let updates: usize = rows[0][5].parse().unwrap();
    assert_eq!(updates, (300 - 40) / 2 + 1);
    assert!(!rows[0][3].is_empty() && !rows[0][4].is_empty());
    let ck: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("checkpoint.json")).unwrap()).unwrap();
    assert_eq!(ck["society"]["groups"], 3);
    let lines = eval(
        &d.join("checkpoint.json"),
        "driving/ring",
        &["warmup_steps=0"],
        &["--steps", "50"],
        &d.join("e.csv"),
    );
    assert_eq!(lines.len(), 1 + 3 * 21);
    // Agents are reported in their training groups (agent i in group i * 3 / 21).
    assert!(
        lines[1..].iter().any(|l| l.starts_with("0,20,2,")),
        "{lines:?}"
    );
}

#[test]
fn bad_config_and_an_exploding_loss_are_clear_errors() {
    let d = dir("bad");
    let out = eftb(
        &[
            "train",
            "--algo",
            "maddpg",
            "--env",
            "mpe/simple_spread",
            "--episodes",
            "1",
            "--seed",
            "0",
            "--out",
            d.to_str().unwrap(),
            "--config",
            "epsilon=0.5",
        ],
        "1",
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("`epsilon`") && err.contains("one of the keys"),
        "{err}"
    );
    // lr = 1e38: the first update blows the weights up; the run stops at that update's step
    // with the loss named, and the checkpoint of the episode before it still loads.
    let out = train(
        "maddpg",
        "mpe/simple_spread",
        &[],
        &[
            "--episodes",
            "5",
            "--checkpoint-every",
            "1",
            "--config",
            "actor_lr=1e38",
            "--config",
            "critic_lr=1e38",
        ],
        &d,
        "1",
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("is not finite")
            && err.contains("_loss")
            && err.contains("env step")
            && err.contains("last good checkpoint"),
        "{err}"
    );
    let lines = eval(
        &d.join("checkpoint.json"),
        "mpe/simple_spread",
        &[],
        &[],
        &d.join("e.csv"),
    );
    assert_eq!(lines.len(), 10);
}
