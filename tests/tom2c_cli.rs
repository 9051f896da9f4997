//! `eftb train --algo tom2c` -> checkpoint -> `eftb eval --method policy` through the binary on
//! `mpe/simple_spread` (its mapped environment), in a 3-group society too; the same run on 1
//! and 2 threads writes the same files; the NaN guard keeps the last good checkpoint; an
//! environment with neither targets nor one shape for all agents is refused naming both; the
//! character variant round-trips on a small ring and on `toy/line`.

mod common;

use std::path::{Path, PathBuf};

use common::cli::{eval_policy as eval, ok};

fn dir(name: &str) -> PathBuf {
    common::cli::fresh_dir("tom2c", name)
}

fn train(env: &str, extra: &[&str], out: &Path, threads: &str) -> std::process::Output {
    common::cli::train("tom2c", env, extra, out, threads)
}

#[test]
fn simple_spread_round_trip_on_one_and_two_threads_and_in_a_society() {
    let env = "mpe/simple_spread";
    let d = dir("spread");
    let extra = ["--episodes", "24"];
    ok(&train(env, &extra, &d, "2"));
    let csv = std::fs::read_to_string(d.join("train.csv")).unwrap();
    let mut lines = csv.lines();
    let head = lines.next().unwrap();
    assert!(
        head.starts_with("episode,env_steps,mean_return,critic_loss,actor_loss,updates,default_return,focal_return,entropy,gamma,send_rate,grad_norm,tom_goal_loss,tom_obs_loss,tom_accuracy,tom_grad_norm"),
        "{head}"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 24);
    // Two iterations of 12 episodes; the 12th row of each carries its A2C update.
    assert_eq!(rows[11][5], "1", "{:?}", rows[11]);
    assert_eq!(rows[23][5], "1", "{:?}", rows[23]);
    let send: f32 = rows[23][10].parse().unwrap();
    assert!((0.0..=1.0).contains(&send), "{:?}", rows[23]);
    let ck = d.join("checkpoint.json");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&ck).unwrap()).unwrap();
    assert_eq!(v["algo"], "tom2c");
    let e = eval(&ck, env, &[], &d.join("eval.csv"));
    assert_eq!(e.lines().count(), 1 + 2 * 3, "{e}");
    let d1 = dir("spread_1");
    ok(&train(env, &extra, &d1, "1"));
    assert_eq!(
        std::fs::read_to_string(d1.join("train.csv")).unwrap(),
        csv,
        "1 vs 2 threads"
    );
    let v1: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d1.join("checkpoint.json")).unwrap())
            .unwrap();
    assert_eq!(v1["policy"], v["policy"]);
    // A 3-group society (each agent its group's character; the team reward their mean).
    let g = dir("groups");
    ok(&train(
        env,
        &["--groups", "3", "--episodes", "12", "--config", "n_envs=6"],
        &g,
        "2",
    ));
    let e = eval(&g.join("checkpoint.json"), env, &[], &g.join("eval.csv"));
    assert_eq!(e.lines().count(), 1 + 2 * 3, "{e}");
    for p in [d, d1, g] {
        let _ = std::fs::remove_dir_all(&p);
    }
}

#[test]
fn a_nan_keeps_the_last_good_checkpoint_and_an_env_without_targets_is_refused() {
    let d = dir("nan");
    // 2 episodes per iteration, an A2C update each: the third update fails.
    let out = train(
        "mpe/simple_spread",
        &[
            "--episodes",
            "8",
            "--checkpoint-every",
            "2",
            "--config",
            "n_envs=2",
            "--config",
            "fault_nan_at_update=2",
        ],
        &d,
        "1",
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("last good checkpoint"), "{err}");
    eval(
        &d.join("checkpoint.json"),
        "mpe/simple_spread",
        &[],
        &d.join("eval.csv"),
    );
    let _ = std::fs::remove_dir_all(&d);
    let r = dir("refused");
    // Discrete actions but no targets, and agents of two shapes (no shared network for the
    // character variant): refused naming both.
    let out = train("mpe/simple_adversary", &["--episodes", "1"], &r, "1");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("mpe/simple_spread")
            && err.contains("target-oriented")
            && err.contains("character variant")
            && err.contains("differ"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&r);
}

/// The character variant on the environments without targets: a small ring (hybrid actions,
/// sensing) and `toy/line` (continuous + boost), each trained, checkpointed and evaluated from
/// the checkpoint; its columns in `train.csv`.
#[test]
fn the_character_variant_round_trips_on_the_ring_and_toy_line() {
    let ring = "driving/ring";
    let params = [
        "--param",
        "agents=4",
        "--param",
        "horizon=30",
        "--param",
        "lanes=2",
        "--param",
        "length=80",
    ];
    let d = dir("ring");
    let mut extra = vec![
        "--episodes",
        "4",
        "--groups",
        "2",
        "--config",
        "n_envs=2",
        "--config",
        "a2c_steps=10",
    ];
    extra.extend_from_slice(&params);
    ok(&train(ring, &extra, &d, "2"));
    let csv = std::fs::read_to_string(d.join("train.csv")).unwrap();
    let mut lines = csv.lines();
    let head = lines.next().unwrap();
    assert!(
        head.starts_with("episode,env_steps,mean_return,critic_loss,actor_loss,updates,default_return,focal_return,entropy,gamma,send_rate,grad_norm,tom_char_loss,tom_obs_loss,tom_char_l1,tom_char_l1_mean,tom_grad_norm"),
        "{head}"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4);
    // Two iterations of 2 episodes of 30 steps: 3 segments, 3 A2C + 1 ToM update (after the
    // last segment; tom_frozen = 5) each, on the iteration's last row.
    assert_eq!(rows[1][5], "4", "{:?}", rows[1]);
    assert_eq!(rows[3][5], "4", "{:?}", rows[3]);
    let l1: f32 = rows[3][14].parse().unwrap();
    let guess: f32 = rows[3][15].parse().unwrap();
    assert!(l1 > 0.0 && guess > 0.0, "{:?}", rows[3]);
    let ck = d.join("checkpoint.json");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&ck).unwrap()).unwrap();
    assert_eq!(v["policy"]["variant"], "character");
    let mut ev = vec!["--groups", "2"];
    ev.extend_from_slice(&params);
    let e = eval(&ck, ring, &ev, &d.join("eval.csv"));
    assert_eq!(e.lines().count(), 1 + 2 * 4, "{e}");
    let l = dir("line");
    ok(&train(
        "toy/line",
        &["--episodes", "24", "--config", "agent_id=true"],
        &l,
        "2",
    ));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(l.join("checkpoint.json")).unwrap()).unwrap();
    assert_eq!(v["policy"]["net"]["shape"]["agent_id"], true);
    let e = eval(
        &l.join("checkpoint.json"),
        "toy/line",
        &[],
        &l.join("eval.csv"),
    );
    assert!(e.lines().count() > 1, "{e}");
    // A checkpoint of one environment's shapes is refused on another's.
    let out = common::run(
        &[
            "eval",
            "--checkpoint",
            l.join("checkpoint.json").to_str().unwrap(),
            "--env",
            ring,
            "--method",
            "policy",
            "--seeds",
            "1",
            "--out",
            l.join("bad.csv").to_str().unwrap(),
        ],
        Some("1"),
        None,
    );
    assert!(!out.status.success());
    for p in [d, l] {
        let _ = std::fs::remove_dir_all(&p);
    }
}
