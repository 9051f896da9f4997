//! Prioritized replay and the authors' TD3 preset through `eftb train`: PER exponents outside
//! [0, 1] refused naming the key and the range with nothing written; the same bits on 1 and 2
//! threads; `--config @configs/eftm-td3.toml` and `--config preset=eftm-td3` give the same
//! run; maddpg and qmix accept `replay=prioritized`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

fn eftb(args: &[&str], threads: &str) -> Output {
    eftb_in(Path::new(env!("CARGO_MANIFEST_DIR")), args, threads)
}

/// `eftb args` run in `cwd`.
fn eftb_in(cwd: &Path, args: &[&str], threads: &str) -> Output {
    common::run(args, Some(threads), Some(cwd))
}

fn ok(args: &[&str], threads: &str) -> Output {
    ok_in(Path::new(env!("CARGO_MANIFEST_DIR")), args, threads)
}

fn ok_in(cwd: &Path, args: &[&str], threads: &str) -> Output {
    let out = eftb_in(cwd, args, threads);
    assert!(
        out.status.success(),
        "eftb {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("eftb_per_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn read(dir: &Path, f: &str) -> Vec<u8> {
    std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(f).display()))
}

#[test]
fn per_exponents_outside_the_unit_interval_are_refused_and_nothing_is_written() {
    let out = tmp("bad");
    for (algo, env) in [
        ("eft", "toy/line"),
        ("td3", "toy/line"),
        ("maddpg", "mpe/simple_spread"),
        ("qmix", "mpe/simple_spread"),
    ] {
        for (kv, key) in [
            ("per_alpha=1.5", "per_alpha"),
            ("per_alpha=-0.1", "per_alpha"),
            ("per_beta=1.01", "per_beta"),
            ("per_beta_final=-1", "per_beta_final"),
        ] {
            let r = eftb(
                &[
                    "train",
                    "--env",
                    env,
                    "--algo",
                    algo,
                    "--episodes",
                    "1",
                    "--steps",
                    "5",
                    "--seed",
                    "0",
                    "--config",
                    "replay=prioritized",
                    "--config",
                    kv,
                    "--out",
                    s(&out),
                ],
                "1",
            );
            let err = String::from_utf8_lossy(&r.stderr);
            assert!(!r.status.success(), "{algo} {kv}: accepted");
            assert!(!err.contains("panicked"), "{err}");
            assert!(
                err.contains(key) && err.contains("[0, 1]"),
                "{algo} {kv}: {err}"
            );
            assert!(!out.exists(), "{algo} {kv}: wrote {}", out.display());
        }
    }
    // An unknown replay kind names the key too.
    let r = eftb(
        &[
            "train",
            "--env",
            "toy/line",
            "--algo",
            "eft",
            "--episodes",
            "1",
            "--seed",
            "0",
            "--config",
            "replay=ranked",
            "--out",
            s(&out),
        ],
        "1",
    );
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("replay"), "{err}");
    assert!(!out.exists());
}

#[test]
fn prioritized_runs_give_the_same_bits_on_one_and_two_threads() {
    for (algo, env, episodes, cfg) in [
        (
            "eft",
            "toy/line",
            "12",
            r#"{"learning_starts":64,"batch_size":32,"replay":"prioritized","per_beta_steps":200}"#,
        ),
        (
            "maddpg",
            "mpe/simple_spread",
            "4",
            r#"{"learning_starts":30,"batch_size":16,"replay":"prioritized","per_beta_steps":60}"#,
        ),
        (
            "qmix",
            "mpe/simple_spread",
            "4",
            r#"{"batch_size":2,"replay":"prioritized","per_beta_steps":60}"#,
        ),
    ] {
        let run = |threads: &str| {
            let out = tmp(&format!("{algo}_threads{threads}"));
            ok(
                &[
                    "train",
                    "--env",
                    env,
                    "--algo",
                    algo,
                    "--episodes",
                    episodes,
                    "--steps",
                    "20",
                    "--seed",
                    "3",
                    "--config",
                    cfg,
                    "--out",
                    s(&out),
                ],
                threads,
            );
            let got = (read(&out, "train.csv"), read(&out, "checkpoint.json"));
            let _ = std::fs::remove_dir_all(&out);
            got
        };
        let one = run("1");
        assert!(one == run("2"), "{algo}: 1 and 2 threads differ");
        // Updates happened (the comparison is not between two untouched networks).
        let csv = String::from_utf8(one.0).unwrap();
        let updates: usize = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(5).unwrap().parse::<usize>().unwrap())
            .sum();
        assert!(updates > 0, "{algo}: {csv}");
    }
}

#[test]
fn the_preset_file_and_the_named_preset_are_the_same_run() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let base = |cwd: &Path, out: &Path, cfg: &str| {
        ok_in(
            cwd,
            &[
                "train",
                "--env",
                "toy/line",
                "--algo",
                "eft",
                "--episodes",
                "4",
                "--steps",
                "20",
                "--seed",
                "1",
                "--config",
                cfg,
                // Later keys override the preset's: small enough to update within the test.
                "--config",
                "learning_starts=40",
                "--config",
                "random_transitions=20",
                "--config",
                "explore_scale_steps=50",
                "--config",
                "buffer_size=1000",
                "--out",
                s(out),
            ],
            "1",
        );
    };
    let (a, b, c) = (tmp("file"), tmp("named"), tmp("relative"));
    base(root, &a, "@configs/eftm-td3.toml");
    base(root, &b, "preset=eftm-td3");
    // The file named relative to another working directory.
    base(&root.join("tests"), &c, "@../configs/eftm-td3.toml");
    for d in [&b, &c] {
        assert!(read(&a, "train.csv") == read(d, "train.csv"));
        assert!(read(&a, "checkpoint.json") == read(d, "checkpoint.json"));
    }
    // The preset's keys are in the run's configuration, the later ones over them.
    let ck: serde_json::Value = serde_json::from_slice(&read(&a, "checkpoint.json")).unwrap();
    let text = ck.to_string();
    for want in [
        r#""hidden":[64,32]"#,
        r#""replay":"prioritized""#,
        r#""per_beta_steps":9000000"#,
        r#""proto_epsilon_greedy":true"#,
        r#""learning_starts":40"#,
        r#""buffer_size":1000"#,
    ] {
        assert!(
            text.contains(want),
            "{want} not in the checkpoint's configuration"
        );
    }
    let csv = String::from_utf8(read(&a, "train.csv")).unwrap();
    let updates: usize = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(5).unwrap().parse::<usize>().unwrap())
        .sum();
    assert!(updates > 0, "{csv}");
    // `eftb algos` lists the preset under eft and td3.
    let algos = String::from_utf8(ok(&["algos", "td3"], "1").stdout).unwrap();
    assert!(
        algos.contains("preset=NAME") && algos.contains("eftm-td3"),
        "{algos}"
    );
    assert!(algos.contains("per_alpha = 0.6"), "{algos}");
    // A preset for another learner, an unknown one and a broken TOML file are refused.
    for (algo, env, cfg, want) in [
        (
            "qmix",
            "mpe/simple_spread",
            "preset=eftm-td3",
            "for eft, td3",
        ),
        ("eft", "toy/line", "preset=nope", "known: eftm-td3"),
        // A TOML file that is no learner configuration: its first unknown key is named.
        ("eft", "toy/line", "@Cargo.toml", "config `bench`"),
    ] {
        let c = tmp("refused");
        let r = eftb(
            &[
                "train",
                "--env",
                env,
                "--algo",
                algo,
                "--episodes",
                "1",
                "--seed",
                "0",
                "--config",
                cfg,
                "--out",
                s(&c),
            ],
            "1",
        );
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && err.contains(want), "{cfg}: {err}");
        assert!(!c.exists());
    }
    for d in [&a, &b, &c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn maddpg_and_qmix_train_with_prioritized_replay() {
    for (algo, extra) in [
        ("maddpg", r#"{"learning_starts":50,"batch_size":16}"#),
        ("qmix", r#"{"batch_size":2,"batch_unit":"episodes"}"#),
        (
            "qmix",
            r#"{"batch_size":16,"batch_unit":"transitions","update_interval":5}"#,
        ),
    ] {
        let out = tmp(algo);
        ok(
            &[
                "train",
                "--env",
                "mpe/simple_spread",
                "--algo",
                algo,
                "--episodes",
                "6",
                "--steps",
                "25",
                "--seed",
                "0",
                "--config",
                "replay=prioritized",
                "--config",
                extra,
                "--out",
                s(&out),
            ],
            "1",
        );
        let csv = String::from_utf8(read(&out, "train.csv")).unwrap();
        assert_eq!(csv.lines().count(), 7, "{csv}");
        let last = csv.lines().last().unwrap();
        let loss: f32 = last.split(',').nth(3).unwrap().parse().unwrap();
        assert!(loss.is_finite(), "{algo}: {last}");
        let _ = std::fs::remove_dir_all(&out);
    }
}
