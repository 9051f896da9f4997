//! `eftb train --resume DIR`: a run interrupted (stopped, or killed with SIGKILL between
//! checkpoints) and resumed equals an uninterrupted run bit for bit (train.csv, checkpoint.json,
//! the training state); a folder of another environment, algorithm or configuration is refused
//! naming the flag, and a corrupted state file is refused before anything is written.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn eftb(args: &[&str]) -> Output {
    common::run(args, None, None)
}

fn ok(args: &[&str]) -> Output {
    let out = eftb(args);
    assert!(
        out.status.success(),
        "eftb {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn refused(args: &[&str]) -> String {
    let out = eftb(args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "eftb {args:?} should be refused");
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("eftb_resume_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The files a finished run leaves, byte for byte (`train_eval.csv` where the run evaluates
/// during training).
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    [
        "train.csv",
        "checkpoint.json",
        "train_state.bin",
        "train_eval.csv",
    ]
    .iter()
    .filter(|f| **f != "train_eval.csv" || dir.join(f).is_file())
    .map(|f| {
        let b = std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        (f.to_string(), b)
    })
    .collect()
}

fn assert_same(a: &Path, b: &Path) {
    let (fa, fb) = (files(a), files(b));
    assert_eq!(
        fa.len(),
        fb.len(),
        "{} and {} leave other files",
        a.display(),
        b.display()
    );
    for ((f, x), (_, y)) in fa.into_iter().zip(fb) {
        assert!(
            x == y,
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

const LINE: &[&str] = &[
    "train",
    "--env",
    "toy/line",
    "--algo",
    "eft",
    "--steps",
    "20",
    "--seed",
    "5",
    "--config",
    r#"{"learning_starts":32,"batch_size":16,"hidden":[16,16],"buffer_size":600}"#,
    // Evaluation during training: its rows survive the interruption and the extension.
    "--eval-every",
    "7",
    "--eval-episodes",
    "2",
];

fn line(out: &Path, episodes: &str, every: &str) -> Vec<String> {
    let mut v: Vec<String> = LINE.iter().map(|x| x.to_string()).collect();
    v.extend(
        [
            "--episodes",
            episodes,
            "--checkpoint-every",
            every,
            "--out",
            s(out),
        ]
        .iter()
        .map(|x| x.to_string()),
    );
    v
}

fn run_vec(v: &[String]) -> Output {
    let refs: Vec<&str> = v.iter().map(|x| x.as_str()).collect();
    ok(&refs)
}

#[test]
fn a_run_killed_between_checkpoints_resumes_to_the_uninterrupted_result() {
    let whole = tmp("whole");
    let killed = tmp("killed");
    // 300 episodes of 20 steps, a checkpoint every 5; the ring buffer (600) wraps.
    run_vec(&line(&whole, "300", "5"));
    let v = line(&killed, "300", "5");
    let mut child = Command::new(env!("CARGO_BIN_EXE_eftb"))
        .args(&v)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let state = killed.join("train_state.bin");
    let t0 = Instant::now();
    while !state.exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(t0.elapsed() < Duration::from_secs(120), "no checkpoint");
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(30));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run finished before it could be killed"
    );
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let csv = std::fs::read_to_string(killed.join("train.csv")).unwrap();
    let done = csv.lines().count() - 1;
    assert!(done > 0 && done < 300, "{done} episodes at the kill");
    // Only the folder: every other flag comes from the recorded run.
    ok(&["train", "--resume", s(&killed)]);
    assert_same(&whole, &killed);
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&killed);
}

#[test]
fn a_finished_mpe_run_extends_to_the_longer_run_bit_for_bit() {
    let long = tmp("mpe_long");
    let short = tmp("mpe_short");
    let base = |out: &Path, episodes: &str| -> Vec<String> {
        [
            "train",
            "--env",
            "mpe/simple_spread",
            "--algo",
            "td3",
            "--steps",
            "15",
            "--seed",
            "2",
            "--config",
            "learning_starts=20",
            "--config",
            r#"{"batch_size":8,"hidden":[16]}"#,
            "--checkpoint-every",
            "2",
            // The short run's final evaluation (episode 3) is not the long run's: dropped on
            // the extension.
            "--eval-every",
            "2",
            "--episodes",
            episodes,
            "--out",
            s(out),
        ]
        .iter()
        .map(|x| x.to_string())
        .collect()
    };
    run_vec(&base(&long, "6"));
    run_vec(&base(&short, "3"));
    // The budget may change on resume; the rest must agree (here: given again, the same).
    let mut again = base(&short, "6");
    again.push("--resume".into());
    again.push(s(&short).into());
    run_vec(&again);
    assert_same(&long, &short);
    let _ = std::fs::remove_dir_all(&long);
    let _ = std::fs::remove_dir_all(&short);
}

#[test]
fn a_prioritized_run_extends_to_the_longer_run_bit_for_bit() {
    // The ring buffer (300) wraps and the priorities with it; beta anneals across the resume.
    let long = tmp("per_long");
    let short = tmp("per_short");
    let base = |out: &Path, episodes: &str| -> Vec<String> {
        [
            "train",
            "--env",
            "toy/line",
            "--algo",
            "eft",
            "--steps",
            "20",
            "--seed",
            "4",
            "--config",
            r#"{"learning_starts":32,"batch_size":16,"hidden":[16,16],"buffer_size":300}"#,
            "--config",
            "replay=prioritized",
            "--config",
            "per_beta_final=1",
            "--config",
            "per_beta_steps=500",
            "--checkpoint-every",
            "5",
            "--episodes",
            episodes,
            "--out",
            s(out),
        ]
        .iter()
        .map(|x| x.to_string())
        .collect()
    };
    run_vec(&base(&long, "40"));
    run_vec(&base(&short, "20"));
    let mut again = base(&short, "40");
    again.push("--resume".into());
    again.push(s(&short).into());
    run_vec(&again);
    assert_same(&long, &short);
    // The state carries the priorities: a uniform run's state is smaller by them.
    let uniform = tmp("per_uniform");
    let mut u = base(&uniform, "40");
    let at = u.iter().position(|a| a == "replay=prioritized").unwrap();
    u[at] = "replay=uniform".into();
    run_vec(&u);
    // The learner's part of the file: all of it but the JSON header, whose train.csv rows (the
    // losses as text) differ in length from run to run.
    let size = |d: &Path| {
        let header = eftb::train_state::open(d).unwrap().header;
        let json = serde_json::to_vec(&header).unwrap().len() as u64;
        std::fs::metadata(d.join("train_state.bin")).unwrap().len() - json
    };
    assert_eq!(size(&long), size(&uniform) + 8 * (3 + 300));
    for d in [&long, &short, &uniform] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn resume_refuses_another_run_and_corrupted_files() {
    let dir = tmp("bad");
    run_vec(&line(&dir, "4", "2"));
    let before = files(&dir);
    let d = s(&dir);
    let r = |extra: &[&str]| {
        let mut v = vec!["train", "--resume", d];
        v.extend_from_slice(extra);
        refused(&v)
    };
    let e = r(&["--env", "mpe/simple_spread"]);
    assert!(
        e.contains("--env mpe/simple_spread") && e.contains("toy/line"),
        "{e}"
    );
    let e = r(&["--algo", "td3"]);
    assert!(e.contains("--algo td3") && e.contains("eft"), "{e}");
    let e = r(&["--seed", "6"]);
    assert!(e.contains("--seed 6") && e.contains('5'), "{e}");
    let e = r(&["--config", "tau=0.5"]);
    assert!(e.contains("tau=0.5") && e.contains("tau=0.001"), "{e}");
    let e = r(&["--relabel", "0.5"]);
    assert!(e.contains("relabel=0.5"), "{e}");
    let e = r(&["--steps", "7"]);
    assert!(e.contains("--steps 7") && e.contains("20"), "{e}");
    let e = r(&["--param", "max_steps=9"]);
    assert!(e.contains("max_steps"), "{e}");
    let e = r(&["--space", r#"{"kind":"box","low":[0,0],"high":[0.5,1]}"#]);
    assert!(e.contains("--space"), "{e}");
    let e = r(&["--groups", "2"]);
    assert!(e.contains("--groups 2"), "{e}");
    let e = r(&["--out", s(&std::env::temp_dir())]);
    assert!(e.contains("--out"), "{e}");
    // Nothing was written by the refusals.
    assert!(before == files(&dir));

    // A flipped byte anywhere, or a truncated file: refused, nothing written.
    let state = dir.join("train_state.bin");
    let good = std::fs::read(&state).unwrap();
    for at in [20, good.len() / 2, good.len() - 3] {
        let mut bad = good.clone();
        bad[at] ^= 0x01;
        std::fs::write(&state, &bad).unwrap();
        let e = r(&["--episodes", "6"]);
        assert!(e.contains("corrupted") && e.contains("checksum"), "{e}");
    }
    std::fs::write(&state, &good[..good.len() - 100]).unwrap();
    let e = r(&["--episodes", "6"]);
    assert!(e.contains("corrupted"), "{e}");
    std::fs::write(&state, &good).unwrap();
    assert!(before == files(&dir), "a refused resume wrote into the run");

    // A folder without a training state, and a learner that cannot resume.
    let e = refused(&["train", "--resume", s(&tmp("empty"))]);
    assert!(
        e.contains("train_state.bin") && e.contains("not found"),
        "{e}"
    );
    let mappo = tmp("mappo");
    let out = ok(&[
        "train",
        "--env",
        "toy/line",
        "--algo",
        "mappo",
        "--episodes",
        "2",
        "--steps",
        "5",
        "--seed",
        "0",
        "--checkpoint-every",
        "1",
        "--out",
        s(&mappo),
    ]);
    let note = String::from_utf8_lossy(&out.stderr);
    assert!(
        note.contains("mappo cannot save its training state"),
        "{note}"
    );
    let e = refused(&["train", "--resume", s(&mappo)]);
    assert!(e.contains("`mappo`") && e.contains("cannot resume"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&mappo);
}
