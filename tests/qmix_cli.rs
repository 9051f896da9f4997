//! `eftb train --algo qmix|vdn|iql` -> checkpoint -> `eftb eval --method policy` through the
//! binary on mpe/simple_spread (discrete) and driving/ring (the 7 x 3 grid, a 2-group
//! society); identical files on 1 and 2 threads; a NaN TD loss stops with an error and keeps
//! the last good checkpoint; a grid on a discrete environment is refused.

mod common;

use std::path::Path;
use std::process::Output;

fn eftb(args: &[&str], threads: &str) -> Output {
    common::run(args, Some(threads), None)
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("eftb_qmix_cli_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Train, then evaluate the checkpoint deterministically; returns the eval CSV.
fn train_eval(algo: &str, env: &str, extra: &[&str], dir: &Path, threads: &str) -> String {
    let d = dir.to_str().unwrap();
    let mut args = vec![
        "train", "--algo", algo, "--env", env, "--seed", "2", "--out", d,
    ];
    args.extend_from_slice(extra);
    ok(&eftb(&args, threads));
    let ck = dir.join("checkpoint.json");
    let csv = dir.join("eval.csv");
    let mut eargs = vec![
        "eval",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--env",
        env,
        "--method",
        "policy",
        "--seeds",
        "3",
        "--out",
        csv.to_str().unwrap(),
    ];
    if env == "driving/ring" {
        eargs.extend(["--steps", "30"]);
    }
    ok(&eftb(&eargs, threads));
    std::fs::read_to_string(csv).unwrap()
}

#[test]
fn simple_spread_round_trip_and_threads() {
    let cfg = [
        "--episodes",
        "40",
        "--config",
        "batch_size=8",
        "--config",
        "epsilon_anneal_frames=500",
    ];
    for algo in ["qmix", "vdn", "iql"] {
        let a = tmp(&format!("spread_{algo}_1"));
        let b = tmp(&format!("spread_{algo}_2"));
        let e1 = train_eval(algo, "mpe/simple_spread", &cfg, &a, "1");
        let e2 = train_eval(algo, "mpe/simple_spread", &cfg, &b, "2");
        assert!(
            e1.starts_with("seed,agent,group,method,return,default_return"),
            "{e1}"
        );
        assert_eq!(e1.lines().count(), 1 + 3 * 3, "{e1}");
        assert_eq!(e1, e2, "{algo}: eval differs between 1 and 2 threads");
        let t1 = std::fs::read_to_string(a.join("train.csv")).unwrap();
        let t2 = std::fs::read_to_string(b.join("train.csv")).unwrap();
        assert!(t1
            .lines()
            .next()
            .unwrap()
            .contains("focal_return,epsilon,q_taken,grad_norm"));
        assert_eq!(t1, t2, "{algo}: train.csv differs between 1 and 2 threads");
        let c1 = std::fs::read_to_string(a.join("checkpoint.json")).unwrap();
        let c2 = std::fs::read_to_string(b.join("checkpoint.json")).unwrap();
        assert_eq!(c1, c2);
        // Updates happened (the round trip carries a trained policy).
        let last = t1.lines().last().unwrap();
        assert!(last.split(',').nth(5).unwrap() != "0", "{last}");
        let _ = std::fs::remove_dir_all(&a);
        let _ = std::fs::remove_dir_all(&b);
    }
}

#[test]
fn driving_ring_grid_round_trip() {
    let d = tmp("ring");
    let eval = train_eval(
        "qmix",
        "driving/ring",
        &[
            "--episodes",
            "2",
            "--steps",
            "50",
            "--groups",
            "2",
            "--config",
            "batch_unit=transitions",
            "--config",
            "batch_size=16",
            "--config",
            "update_interval=10",
            "--config",
            "levels=7",
        ],
        &d,
        "1",
    );
    assert_eq!(eval.lines().count(), 1 + 3 * 21, "{eval}");
    let ck = std::fs::read_to_string(d.join("checkpoint.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&ck).unwrap();
    assert!(
        ck.contains("\"levels\":7"),
        "the grid is saved with the run"
    );
    assert!(v.to_string().contains("mixers"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_input_through_the_cli() {
    let d = tmp("bad");
    let ds = d.to_str().unwrap();
    let base = [
        "train",
        "--algo",
        "qmix",
        "--env",
        "mpe/simple_spread",
        "--seed",
        "0",
        "--out",
        ds,
    ];
    let run = |extra: &[&str]| {
        let mut a = base.to_vec();
        a.extend_from_slice(extra);
        eftb(&a, "1")
    };
    for (cfg, want) in [
        ("levels=7", "`levels`"),
        ("levels=0", "`levels`"),
        ("epsilon_finish=1.5", "`epsilon_finish`"),
    ] {
        let out = run(&["--episodes", "3", "--config", cfg]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{cfg}: {err}");
    }
    // A NaN TD loss: the run stops naming the loss, and the checkpoint of the last good
    // episode is kept and loads.
    let out = run(&[
        "--episodes",
        "200",
        "--checkpoint-every",
        "1",
        "--config",
        "lr=1e30",
        "--config",
        "batch_size=2",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("critic_loss is not finite") && err.contains("last good checkpoint"),
        "{err}"
    );
    let ck = d.join("checkpoint.json");
    let csv = d.join("eval.csv");
    ok(&eftb(
        &[
            "eval",
            "--checkpoint",
            ck.to_str().unwrap(),
            "--env",
            "mpe/simple_spread",
            "--method",
            "policy",
            "--seeds",
            "1",
            "--out",
            csv.to_str().unwrap(),
        ],
        "1",
    ));
    let _ = std::fs::remove_dir_all(&d);
}
