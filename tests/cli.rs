//! The `eftb` command line, as a user runs it.

mod common;
use common::eftb;

fn tmp(name: &str) -> std::path::PathBuf {
    common::tmp("cli", name)
}

#[test]
fn envs_lists_scenarios_with_spaces_and_params() {
    let (ok, out, _) = eftb(&["envs"]);
    assert!(ok);
    assert!(out.contains("toy/line"));
    assert!(out.contains("reward components: progress, effort"));
    assert!(out.contains("max_steps"));
}

#[test]
fn rollout_writes_rows_per_episode_and_agent() {
    let p = tmp("r.csv");
    let ps = p.to_str().unwrap();
    let (ok, out, err) = eftb(&[
        "rollout",
        "--env",
        "toy/line",
        "--param",
        "n=3",
        "--policy",
        "random",
        "--episodes",
        "7",
        "--seed",
        "2",
        "--out",
        ps,
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("95% CI"), "{out}");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("episode,agent,return"));
    assert_eq!(lines.count(), 21);
    // Same seed, same file.
    let first = text.clone();
    assert!(
        eftb(&[
            "rollout",
            "--env",
            "toy/line",
            "--param",
            "n=3",
            "--episodes",
            "7",
            "--seed",
            "2",
            "--out",
            ps
        ])
        .0
    );
    assert_eq!(std::fs::read_to_string(&p).unwrap(), first);
}

#[test]
fn bad_input_names_the_field_and_exits_nonzero() {
    let (ok, _, err) = eftb(&["rollout", "--env", "toy/line", "--param", "n=99"]);
    assert!(!ok);
    assert!(err.contains("'n'") && err.contains("1..=16"), "{err}");
    let (ok, _, err) = eftb(&["rollout", "--env", "toy/line", "--param", "bogus=1"]);
    assert!(!ok && err.contains("unknown parameter 'bogus'"), "{err}");
    let (ok, _, err) = eftb(&["rollout", "--env", "no/such"]);
    assert!(!ok && err.contains("unknown environment"), "{err}");
    let (ok, _, err) = eftb(&["rollout", "--env", "toy/line", "--character", "1,x"]);
    assert!(!ok && err.contains("character"), "{err}");
    assert!(!err.contains("panicked"));
    let (ok, _, err) = eftb(&[
        "replay",
        "--env",
        "toy/line",
        "--init",
        "/nonexistent.json",
        "--actions",
        "a.csv",
        "--out",
        "t.csv",
    ]);
    assert!(!ok && err.contains("/nonexistent.json"), "{err}");
}

#[test]
fn replay_from_state_and_actions() {
    let init = tmp("init.json");
    std::fs::write(&init, r#"{"x":[0.0,0.5],"goal":[1.0,-1.0],"step":0}"#).unwrap();
    let acts = tmp("acts.csv");
    std::fs::write(&acts, "step,agent,discrete,a0\n0,0,0,1.0\n0,1,0,-1.0\n").unwrap();
    let out = tmp("traj.csv");
    let (ok, _, err) = eftb(&[
        "replay",
        "--env",
        "toy/line",
        "--init",
        init.to_str().unwrap(),
        "--actions",
        acts.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), 5);
    // Agent 0 moved 0.1 toward its goal: progress 10 * 0.1 = 1, effort -1, reward 1 - 0.1.
    let r: Vec<&str> = rows[3].split(',').collect();
    assert_eq!(&r[..2], &["1", "0"]);
    assert!(
        (r[2].parse::<f32>().unwrap() - 0.9).abs() < 1e-5,
        "{}",
        rows[3]
    );
}
