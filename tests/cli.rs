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

/// `eftb envs ID` names what a learner or method can rely on.
#[test]
fn envs_lists_capabilities() {
    let (ok, out, _) = eftb(&["envs", "driving/ring-eftm"]);
    assert!(ok);
    for c in [
        "action masks no",
        "global state: the backend's own",
        "restorable state yes",
        "rendering yes",
        "kinematic imagination yes",
    ] {
        assert!(out.contains(c), "{c} in {out}");
    }
    let (_, out, _) = eftb(&["envs", "mpe/simple_spread"]);
    assert!(out.contains("global state: the agents' observations concatenated (54 values)"));
    assert!(out.contains("rendering yes"), "{out}");
    let (_, out, _) = eftb(&["envs", "toy/line"]);
    assert!(out.contains("rendering no"), "{out}");
}

/// A state a user can write (issue 24): `rollout --save-state STEP:FILE` writes the first
/// episode's state after STEP steps, equal to the state reached by hand, and `replay` starts
/// from it; a step past the episode is refused naming the flag and the allowed range.
#[test]
fn rollout_saves_a_state_replay_starts_from() {
    use eftb_api::Env;
    let d = tmp("save_state");
    std::fs::create_dir_all(&d).unwrap();
    let file = d.join("s3.json");
    let arg = format!("3:{}", file.display());
    let (ok, out, err) = eftb(&[
        "rollout",
        "--env",
        "toy/line",
        "--policy",
        "zero",
        "--episodes",
        "2",
        "--seed",
        "5",
        "--save-state",
        &arg,
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("state after step 3 of episode 0"), "{out}");
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    let mut env = eftb_api::toy::LineWorld::new(2, 25);
    env.reset(eftb_api::seed::derive(5, 0)).unwrap();
    for _ in 0..3 {
        let a: Vec<_> = (0..2).map(|i| env.null_action(i)).collect();
        env.step(&a).unwrap();
    }
    assert_eq!(saved, env.state());
    let acts = d.join("a.csv");
    std::fs::write(&acts, "step,agent,discrete,a0\n0,0,0,0.5\n0,1,1,-0.5\n").unwrap();
    let traj = d.join("t.csv");
    let (ok, _, err) = eftb(&[
        "replay",
        "--env",
        "toy/line",
        "--init",
        file.to_str().unwrap(),
        "--actions",
        acts.to_str().unwrap(),
        "--out",
        traj.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let bad = format!("99:{}", d.join("x.json").display());
    let (ok, _, err) = eftb(&[
        "rollout",
        "--env",
        "toy/line",
        "--episodes",
        "1",
        "--save-state",
        &bad,
    ]);
    assert!(
        !ok && err.contains("--save-state 99") && err.contains("allowed 0..=25"),
        "{err}"
    );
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

/// `eftb envs | head -1`: a reader that closes the pipe early ends the command quietly
/// (killed by SIGPIPE, as `cat` is), never with a panic from `println!`.
#[cfg(unix)]
#[test]
fn closed_pipe_ends_quietly() {
    use std::io::{BufRead, BufReader};
    use std::os::fd::{FromRawFd, OwnedFd};
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};
    let check = |status: std::process::ExitStatus, stderr: &[u8]| {
        let stderr = String::from_utf8_lossy(stderr);
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(
            status.success() || status.signal() == Some(libc::SIGPIPE),
            "{status:?}: {stderr}"
        );
    };
    // A pipe whose reader is closed before the first write: deterministic, whatever the
    // pipe's buffer size.
    let mut fds = [0; 2];
    // SAFETY: `fds` has room for the two descriptors `pipe` writes.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    // SAFETY: both descriptors were just opened by `pipe` and are owned here only.
    let (reader, writer) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
        .arg("envs")
        .stdout(Stdio::from(writer))
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
    check(out.status, &out.stderr);
    // As `head -1` does: read one line, then close.
    let mut child = Command::new(env!("CARGO_BIN_EXE_eftb"))
        .arg("envs")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.contains('/'), "{line}");
    let out = child.wait_with_output().unwrap();
    check(out.status, &out.stderr);
}

#[test]
fn envs_filter_matching_nothing_says_so_and_exits_2() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_eftb"))
        .args(["envs", "nomatch"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(out.stdout.is_empty());
    assert!(
        err.contains("no scenario id contains 'nomatch'") && err.contains("`eftb envs`"),
        "{err}"
    );
    // A filter that matches lists only the matching scenarios.
    let (ok, out, err) = eftb(&["envs", "toy/"]);
    assert!(
        ok && out.contains("toy/line") && !out.contains("driving/ring"),
        "{err}"
    );
}

#[test]
fn one_episode_prints_no_interval_not_infinity() {
    let (ok, out, err) = eftb(&["rollout", "--env", "toy/line", "--episodes", "1"]);
    assert!(ok, "{err}");
    assert!(out.contains("(n = 1, no interval)"), "{out}");
    assert!(!out.contains("inf") && !out.contains('±'), "{out}");
}

/// Values the action space has no room for are refused, naming the row and column, before
/// anything is written: extra `aN` columns, continuous values on a discrete-only space, and a
/// discrete value on a space without one.
#[test]
fn replay_refuses_values_the_action_space_cannot_take() {
    let init = tmp("refuse_init.json");
    std::fs::write(&init, r#"{"x":[0.0,0.5],"goal":[1.0,-1.0],"step":0}"#).unwrap();
    let run_with = |env: &str, extra: &[&str], actions: &str| {
        let acts = tmp("refuse_acts.csv");
        std::fs::write(&acts, actions).unwrap();
        let out = tmp("refuse_traj.csv");
        let _ = std::fs::remove_file(&out);
        let mut args = vec![
            "replay",
            "--env",
            env,
            "--init",
            init.to_str().unwrap(),
            "--actions",
            acts.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let (ok, _, err) = eftb(&args);
        assert!(!ok, "accepted {actions:?} on {env}");
        assert!(!out.exists(), "wrote a trajectory for refused actions");
        assert!(!err.contains("panicked"), "{err}");
        err
    };
    let run = |env: &str, actions: &str| run_with(env, &[], actions);
    // toy/line: box[1] + discrete; a1 is beyond its one continuous value.
    let err = run(
        "toy/line",
        "step,agent,discrete,a0,a1\n0,0,0,1.0,0.5\n0,1,0,-1.0,\n",
    );
    assert!(
        err.contains("row 2") && err.contains("column 'a1'") && err.contains("a0..a0"),
        "{err}"
    );
    // An empty extra column is fine (a mixed fleet may leave it empty for some agents).
    let acts = tmp("ok_acts.csv");
    std::fs::write(
        &acts,
        "step,agent,discrete,a0,a1\n0,0,0,1.0,\n0,1,0,-1.0,\n",
    )
    .unwrap();
    let out = tmp("ok_traj.csv");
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
    // mpe/simple_spread: discrete {0..4} only; a continuous value in a0 is refused.
    let err = run(
        "mpe/simple_spread",
        "step,agent,discrete,a0\n0,0,1,0.5\n0,1,1,\n0,2,1,\n",
    );
    assert!(
        err.contains("row 2") && err.contains("column 'a0'") && err.contains("discrete-only"),
        "{err}"
    );
    // With continuous actions (box[5], no discrete part) a discrete value is refused.
    let err = run_with(
        "mpe/simple_spread",
        &["--param", "continuous_actions=true"],
        "step,agent,discrete,a0,a1,a2,a3,a4\n0,0,,0,0,0,0,0\n0,1,2,0,0,0,0,0\n0,2,,0,0,0,0,0\n",
    );
    assert!(
        err.contains("row 3")
            && err.contains("column 'discrete'")
            && err.contains("no discrete part"),
        "{err}"
    );
}

/// Absurd counts are refused before anything runs or is allocated, naming the flag (or
/// parameter, or config key) and the allowed range.
#[test]
fn absurd_counts_are_refused_naming_the_flag_and_range() {
    let huge = "1000000000000";
    let ck = tmp("absurd_ck.json");
    let ck = ck.to_str().unwrap();
    let out = tmp("absurd_out");
    let out = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str, &str)> = vec![
        (
            vec!["rollout", "--env", "toy/line", "--episodes", huge],
            "--episodes",
            "1..=10000000",
        ),
        (
            vec!["rollout", "--env", "driving/ring", "--episodes", "10000000"],
            "--episodes 10000000",
            "1..=4761904 for the 21 agents",
        ),
        (
            vec![
                "train",
                "--env",
                "toy/line",
                "--algo",
                "eft",
                "--seed",
                "0",
                "--out",
                out,
                "--episodes",
                huge,
            ],
            "--episodes",
            "1..=10000000",
        ),
        (
            vec![
                "train",
                "--env",
                "toy/line",
                "--algo",
                "eft",
                "--seed",
                "0",
                "--out",
                out,
                "--frames",
                "1000000000000000",
            ],
            "--frames",
            "1..=100000000000",
        ),
        (
            vec![
                "train", "--env", "toy/line", "--algo", "eft", "--seed", "0", "--out", out,
                "--steps", huge,
            ],
            "--steps",
            "1..=10000000",
        ),
        (
            vec![
                "train", "--env", "toy/line", "--algo", "eft", "--seed", "0", "--out", out,
                "--groups", huge,
            ],
            "--groups",
            "1..=1000",
        ),
        (
            vec![
                "train",
                "--env",
                "toy/line",
                "--algo",
                "eft",
                "--seed",
                "0",
                "--out",
                out,
                "--eval-every",
                "0",
            ],
            "--eval-every",
            "1..=10000000",
        ),
        (
            vec![
                "train",
                "--env",
                "toy/line",
                "--algo",
                "eft",
                "--seed",
                "0",
                "--out",
                out,
                "--eval-episodes",
                "3",
            ],
            "--eval-episodes",
            "only with --eval-every",
        ),
        (
            vec![
                "eval",
                "--checkpoint",
                ck,
                "--env",
                "toy/line",
                "--method",
                "proposed",
                "--out",
                out,
                "--seeds",
                huge,
            ],
            "--seeds",
            "1..=1000000",
        ),
        (
            vec![
                "eval",
                "--checkpoint",
                ck,
                "--env",
                "toy/line",
                "--method",
                "proposed",
                "--out",
                out,
                "--seeds",
                "1",
                "--iterations",
                huge,
            ],
            "--iterations",
            "1..=10000000",
        ),
        (
            vec![
                "eval",
                "--checkpoint",
                ck,
                "--env",
                "toy/line",
                "--method",
                "proposed",
                "--out",
                out,
                "--seeds",
                "1",
                "--observe-steps",
                huge,
            ],
            "--observe-steps",
            "1..=10000000",
        ),
        (
            vec![
                "infer",
                "--checkpoint",
                ck,
                "--env",
                "toy/line",
                "--character",
                "0.5,0.5",
                "--seed",
                "0",
                "--out",
                out,
                "--iterations",
                "5",
                "--steps",
                huge,
            ],
            "--steps",
            "1..=10000000",
        ),
        (
            vec![
                "infer",
                "--checkpoint",
                ck,
                "--env",
                "toy/line",
                "--character",
                "0.5,0.5",
                "--seed",
                "0",
                "--out",
                out,
                "--steps",
                "5",
                "--iterations",
                huge,
            ],
            "--iterations",
            "1..=10000000",
        ),
        (
            vec![
                "infer",
                "--checkpoint",
                ck,
                "--env",
                "toy/line",
                "--character",
                "0.5,0.5",
                "--seed",
                "0",
                "--out",
                out,
                "--steps",
                "5",
                "--iterations",
                "5",
                "--restarts",
                huge,
            ],
            "--restarts",
            "1..=10000",
        ),
        (
            vec![
                "rollout",
                "--env",
                "mpe/simple_spread",
                "--param",
                "N=1000000",
            ],
            "'N'",
            "1..=32",
        ),
        (
            vec![
                "rollout",
                "--env",
                "driving/ring",
                "--param",
                "agents=100000000",
            ],
            "'agents'",
            "1..=1000",
        ),
        (
            vec!["rollout", "--env", "toy/line", "--param", "n=100000000"],
            "'n'",
            "1..=16",
        ),
        // The convergence criterion of inference must be a positive L1.
        (
            vec![
                "infer",
                "--checkpoint",
                ck,
                "--env",
                "toy/line",
                "--character",
                "0.5,0.5",
                "--seed",
                "0",
                "--out",
                out,
                "--steps",
                "5",
                "--iterations",
                "5",
                "--converge-l1",
                "0",
            ],
            "--converge-l1",
            "allowed finite values > 0",
        ),
        (
            vec!["report", out, "--converge-l1", "inf"],
            "--converge-l1",
            "allowed finite values > 0",
        ),
        // Replay capacity: refused when full buffers would exceed physical memory (TD3 keeps
        // one buffer per team, MADDPG one joint buffer, QMIX counts joint transitions).
        (
            vec![
                "train",
                "--env",
                "driving/ring",
                "--algo",
                "eft",
                "--seed",
                "0",
                "--out",
                out,
                "--episodes",
                "1",
                "--config",
                "buffer_size=1000000000000",
            ],
            "buffer_size",
            "bytes here, so 1000000000000 need",
        ),
        (
            vec![
                "train",
                "--env",
                "mpe/simple_spread",
                "--algo",
                "maddpg",
                "--seed",
                "0",
                "--out",
                out,
                "--episodes",
                "1",
                "--config",
                "buffer_size=1000000000000",
            ],
            "buffer_size",
            "of physical memory",
        ),
        (
            vec![
                "train",
                "--env",
                "mpe/simple_spread",
                "--algo",
                "qmix",
                "--seed",
                "0",
                "--out",
                out,
                "--episodes",
                "1",
                "--config",
                "buffer_transitions=1000000000000",
            ],
            "buffer_transitions",
            "of physical memory",
        ),
    ];
    for (args, flag, range) in cases {
        let (ok, _, err) = eftb(&args);
        assert!(!ok, "accepted: {args:?}");
        assert!(
            !err.contains("panicked") && !err.contains("memory allocation"),
            "{args:?}: {err}"
        );
        assert!(err.contains(flag) && err.contains(range), "{args:?}: {err}");
    }
    assert!(!std::path::Path::new(out).join("checkpoint.json").exists());
}

/// Bad inputs of issue 24 are refused naming what is wrong (the flag, the key, the file and
/// line) and the allowed values; an out-of-space character is warned about.
#[test]
fn bad_inputs_name_the_field_and_the_allowed_values() {
    let d = tmp("bad_inputs");
    std::fs::create_dir_all(&d).unwrap();
    let ck_dir = d.join("ck");
    let ck_dir = ck_dir.to_str().unwrap();
    let refused = |args: &[&str], want: &[&str]| {
        let (ok, _, err) = eftb(args);
        assert!(!ok, "{args:?} was accepted");
        for w in want {
            assert!(err.contains(w), "{args:?}: `{w}` not in {err}");
        }
    };
    let train = [
        "train",
        "--env",
        "toy/line",
        "--algo",
        "eft",
        "--episodes",
        "2",
        "--seed",
        "0",
    ];
    let with = |extra: &[&'static str]| -> Vec<&str> {
        let mut v: Vec<&str> = train.to_vec();
        v.extend_from_slice(&["--out", ck_dir]);
        v.extend_from_slice(extra);
        v
    };
    refused(
        &with(&["--config", r#"{"actor_lr": "fast"}"#]),
        &["`actor_lr` = fast", "allowed a finite number"],
    );
    refused(
        &with(&["--config", "@/nonexistent/missing.json"]),
        &["--config /nonexistent/missing.json: cannot read it"],
    );
    let scenario = d.join("s.toml");
    std::fs::write(&scenario, "lanes = 3\nagents = \"three\"\n").unwrap();
    let file = format!("file={}", scenario.display());
    refused(
        &[
            "rollout",
            "--env",
            "driving/ring",
            "--param",
            &file,
            "--episodes",
            "1",
        ],
        &[
            "line 2, key `agents`",
            "allowed: integer in 1..=1000",
            "s.toml",
        ],
    );
    refused(
        &[
            "render",
            "--env",
            "driving/ring",
            "--every",
            "0",
            "--out",
            ck_dir,
        ],
        &["--every", "0: allowed 1 or more"],
    );
    // A checkpoint to infer with: --noise -1 is refused by our check, not a bare usage line.
    let (ok, _, err) = eftb(&with(&[
        "--config",
        "learning_starts=8",
        "--config",
        "batch_size=4",
    ]));
    assert!(ok, "{err}");
    let ck = format!("{ck_dir}/checkpoint.json");
    let out = d.join("i.csv");
    let infer = |extra: &[&str]| -> (bool, String, String) {
        let mut v = vec![
            "infer",
            "--checkpoint",
            &ck,
            "--env",
            "toy/line",
            "--steps",
            "5",
            "--iterations",
            "2",
            "--seed",
            "0",
            "--out",
            out.to_str().unwrap(),
        ];
        v.extend_from_slice(extra);
        eftb(&v)
    };
    let (ok, _, err) = infer(&["--character", "0.5,0.5", "--noise", "-1"]);
    assert!(
        !ok && err.contains("--noise -1: must be a finite value >= 0"),
        "{err}"
    );
    // Outside the checkpoint's [0, 1]^2 space: inferred, with a warning naming the flag.
    let (ok, _, err) = infer(&["--character", "1.5,0.5"]);
    assert!(ok, "{err}");
    assert!(
        err.contains("warning: --character 1.5,0.5: outside the space inference searches"),
        "{err}"
    );
}
