//! `smax/<map>` through the binary (with the `python` feature): `eftb envs` lists the maps with
//! their parameters; `eftb rollout --policy random` respects SMAX's masks; QMIX and MAPPO train a few episodes on smax/2s3z with finite losses, the
//! win metric in `train.csv`, and `eftb eval --method policy` reports the win rate.

#![cfg(feature = "python")]

mod common;

use std::path::PathBuf;
use std::process::Output;

fn eftb(args: &[&str]) -> Output {
    common::run(args, None, None)
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("eftb_smax_cli_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The column `name` of a CSV, as strings.
fn column(csv: &str, name: &str) -> Vec<String> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    lines
        .map(|l| l.split(',').nth(k).unwrap().to_string())
        .collect()
}

#[test]
fn envs_lists_the_smax_maps_with_their_parameters() {
    let text = ok(&eftb(&["envs", "smax"]));
    for id in ["smax/2s3z", "smax/3s5z_vs_3s6z", "smax/6h_vs_8z"] {
        assert!(text.contains(id), "{text}");
    }
    for param in [
        "won_battle_bonus",
        "max_steps",
        "enemy_shoots",
        "attack_mode",
    ] {
        assert!(text.contains(param), "{text}");
    }
    // The random policy of `eftb rollout` draws among the available actions only.
    let text = ok(&eftb(&[
        "rollout",
        "--env",
        "smax/2s3z",
        "--policy",
        "random",
        "--episodes",
        "2",
    ]));
    assert!(text.contains("ally_4"), "{text}");
}

#[test]
fn qmix_and_mappo_train_on_2s3z_and_eval_reports_the_win_rate() {
    for (algo, cfg) in [
        ("qmix", vec!["--config", "batch_size=2"]),
        (
            "mappo",
            vec!["--config", "n_envs=2", "--config", "epochs=2"],
        ),
    ] {
        let dir = tmp(algo);
        let d = dir.to_str().unwrap();
        let mut args = vec![
            "train",
            "--algo",
            algo,
            "--env",
            "smax/2s3z",
            "--frames",
            "300",
            "--seed",
            "1",
            "--out",
            d,
        ];
        args.extend(&cfg);
        ok(&eftb(&args));
        let csv = std::fs::read_to_string(dir.join("train.csv")).unwrap();
        let losses: Vec<f32> = column(&csv, "critic_loss")
            .iter()
            .filter(|c| !c.is_empty())
            .map(|c| c.parse().unwrap())
            .collect();
        assert!(!losses.is_empty(), "{algo}: no update ran\n{csv}");
        assert!(losses.iter().all(|l| l.is_finite()), "{algo}: {losses:?}");
        for w in column(&csv, "m_won") {
            assert!(w == "0" || w == "1", "{algo}: m_won {w}");
        }
        if algo == "qmix" {
            let ck = dir.join("checkpoint.json");
            let out = dir.join("eval.csv");
            let text = ok(&eftb(&[
                "eval",
                "--checkpoint",
                ck.to_str().unwrap(),
                "--env",
                "smax/2s3z",
                "--method",
                "policy",
                "--seeds",
                "2",
                "--out",
                out.to_str().unwrap(),
            ]));
            // The win rate: k of the 2 seeds, its share and a Wilson interval inside [0, 1]
            // (or, if both seeds gave one episode, that value without an interval).
            let line = text
                .lines()
                .find(|l| l.contains("episode metric won:"))
                .unwrap_or_else(|| panic!("no win rate in {text}"));
            if line.contains("Wilson") {
                let rest = line.split("won:").nth(1).unwrap().trim();
                let (kn, tail) = rest.split_once(" = ").unwrap();
                let (k, n) = kn.split_once('/').unwrap();
                let (k, n): (usize, usize) = (k.parse().unwrap(), n.parse().unwrap());
                assert!(n == 2 && k <= n, "{line}");
                let nums: Vec<f64> = tail
                    .replace(['[', ']', ','], " ")
                    .split_whitespace()
                    .filter_map(|t| t.parse().ok())
                    .collect();
                let (p, lo, hi) = (nums[0], nums[1], nums[2]);
                assert!((p - k as f64 / n as f64).abs() < 1e-9, "{line}");
                assert!(0.0 <= lo && lo <= p && p <= hi && hi <= 1.0, "{line}");
            } else {
                assert!(line.contains("no interval"), "{line}");
            }
            let eval = std::fs::read_to_string(out).unwrap();
            assert_eq!(eval.lines().count(), 1 + 2 * 5, "{eval}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
