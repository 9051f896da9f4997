//! `eftb train`, `eftb infer`, `eftb eval` end to end on `toy/line`: files and columns, a clear
//! error for a mismatched environment, identical results on 1 and 2 threads.

mod common;

fn eftb(args: &[&str], threads: &str) -> std::process::Output {
    common::run(args, Some(threads), None)
}

#[test]
fn train_infer_eval_end_to_end() {
    let dir = std::env::temp_dir().join(format!("eftb_cli_learn_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let space = r#"{"kind":"box","low":[0.2,0],"high":[1,2]}"#;
    let out = eftb(
        &[
            "train",
            "--env",
            "toy/line",
            "--algo",
            "eft",
            "--episodes",
            "12",
            "--steps",
            "20",
            "--seed",
            "3",
            "--out",
            d,
            "--space",
            space,
            "--config",
            r#"{"learning_starts":64,"batch_size":32}"#,
        ],
        "1",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let train = std::fs::read_to_string(dir.join("train.csv")).unwrap();
    let mut lines = train.lines();
    // TD3's six columns first (scripts rely on them), then the additions.
    assert_eq!(
        lines.next().unwrap(),
        "episode,env_steps,mean_return,critic_loss,actor_loss,updates,default_return,focal_return"
    );
    assert_eq!(lines.count(), 12);
    let ck = dir.join("checkpoint.json");
    let ck = ck.to_str().unwrap();

    let inf = dir.join("infer.csv");
    let out = eftb(
        &[
            "infer",
            "--checkpoint",
            ck,
            "--env",
            "toy/line",
            "--character",
            "0.5,1.0",
            "--steps",
            "50",
            "--iterations",
            "20",
            "--noise",
            "0.05",
            "--seed",
            "1",
            "--out",
            inf.to_str().unwrap(),
        ],
        "1",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&inf).unwrap();
    assert!(text.starts_with("iteration,c_1,c_2,l1,loglik\n"));
    assert_eq!(text.lines().count(), 21);

    // A checkpoint for 2 agents does not fit 3.
    // `eftb infer` on the trained checkpoint with extra flags and a character.
    let infer = |extra: &[&str], character: &str| {
        let mut args = vec!["infer", "--checkpoint", ck, "--env", "toy/line"];
        args.extend_from_slice(extra);
        let inf = inf.to_str().unwrap();
        args.extend([
            "--character",
            character,
            "--steps",
            "5",
            "--iterations",
            "2",
        ]);
        args.extend(["--seed", "1", "--out", inf]);
        eftb(&args, "1")
    };
    let out = infer(&["--param", "n=3"], "0.5,1.0");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("number of agents"), "{err}");
    // Another episode length is fine: it changes neither observation nor action.
    let out = infer(&["--param", "max_steps=7"], "0.5,1.0");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A wrong character length names the flag.
    let out = infer(&[], "0.5");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--character"));
    // The new likelihood and search-space flags: bad values name the field and the range.
    for (extra, want) in [
        (
            &["--discrete-weight=-1"][..],
            "discrete_weight = -1: must be >= 0",
        ),
        (&["--discrete-weight", "NaN"][..], "discrete_weight = NaN"),
        (
            &["--space", r#"{"kind":"box","low":[0],"high":[1]}"#][..],
            "--space (K = 2)",
        ),
        (&["--space", "{not json"][..], "--space"),
        (
            &["--likelihood", "exact"][..],
            "--likelihood `exact`: allowed default, eiv",
        ),
    ] {
        let out = infer(extra, "0.5,1.0");
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{extra:?}: {err}");
    }

    // The errors-in-variables likelihood runs on this policy, and at noise 0 writes the
    // default's trace byte for byte.
    let trace = |extra: &[&str]| {
        let out = infer(extra, "0.5,1.0");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read(&inf).unwrap()
    };
    assert_eq!(trace(&["--likelihood", "eiv"]), trace(&[]));
    assert_ne!(
        trace(&["--likelihood", "eiv", "--noise", "0.2"]),
        trace(&["--noise", "0.2"])
    );

    // `eftb eval` with the checkpoint above; `extra` flags after the common ones.
    let eval = |threads: &str, p: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--checkpoint",
            ck,
            "--env",
            "toy/line",
            "--method",
            "proposed",
            "--groups",
            "2",
            "--seeds",
            "4",
            "--observe-steps",
            "20",
            "--iterations",
            "10",
            "--steps",
            "20",
            "--out",
            p.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        eftb(&args, threads)
    };
    let bad = eval("1", &dir.join("bad.csv"), &["--likelihood", "exact"]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--likelihood `exact`: allowed default, eiv"),
        "{err}"
    );
    assert!(!dir.join("bad.csv").exists());

    let run_eval = |threads: &str, name: &str| {
        let p = dir.join(name);
        let out = eval(threads, &p, &[]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).contains("95% CI"));
        std::fs::read_to_string(p).unwrap()
    };
    let one = run_eval("1", "eval1.csv");
    let two = run_eval("2", "eval2.csv");
    assert!(one.starts_with("seed,agent,group,method,return,default_return,note\n"));
    assert_eq!(one.lines().count(), 1 + 4 * 2);
    assert!(one.contains(",proposed,") && one.contains(",policy,"));
    assert_eq!(one, two, "results differ between 1 and 2 threads");
    // `--likelihood eiv` reaches the proposed method's inference: at noise 0 it is the default.
    let p = dir.join("eval_eiv.csv");
    let out = eval("1", &p, &["--likelihood", "eiv"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::read_to_string(p).unwrap(), one);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_space_file_given_without_at_is_refused_with_the_fix() {
    let dir = std::env::temp_dir().join(format!("eftb_space_at_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("space.json");
    std::fs::write(&file, r#"{"kind":"box","low":[0,0],"high":[1,1]}"#).unwrap();
    let path = file.to_str().unwrap();
    // `eftb infer --space` reads its value through the same function.
    let run = dir.join("run");
    let train = |space: &str| {
        eftb(
            &[
                "train",
                "--env",
                "toy/line",
                "--algo",
                "eft",
                "--episodes",
                "1",
                "--steps",
                "5",
                "--seed",
                "0",
                "--out",
                run.to_str().unwrap(),
                "--space",
                space,
            ],
            "1",
        )
    };
    let out = train(path);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("that is a file, not JSON text") && err.contains(&format!("@{path}")),
        "{err}"
    );
    assert!(!run.exists(), "nothing was written");
    // With the @ the same file is read.
    let out = train(&format!("@{path}"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
