//! The driving world through the `eftb` command line: envs, rollout --trace, render.

mod common;
use common::eftb;

fn tmp(name: &str) -> std::path::PathBuf {
    common::tmp("driving-cli", name)
}

use std::collections::HashMap;

#[test]
fn envs_lists_the_driving_scenarios() {
    let (ok, out, _) = eftb(&["envs"]);
    assert!(ok);
    for id in [
        "driving/ring",
        "driving/ring-humans",
        "driving/ring-single",
        "driving/ring-eftm",
    ] {
        assert!(out.contains(id), "{id} missing");
    }
    assert!(out.contains("reward components: R1, R2, R3 (fixed term: r_fail)"));
}

struct Row {
    step: usize,
    vehicle: usize,
    kind: String,
    lane: usize,
    position: f64,
    collision: u8,
}

fn read_trace(text: &str) -> Vec<Row> {
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "step,vehicle,kind,lane,position,speed,accel,lane_change,safety_intervention,collision"
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 10, "{l}");
            Row {
                step: f[0].parse().unwrap(),
                vehicle: f[1].parse().unwrap(),
                kind: f[2].to_string(),
                lane: f[3].parse().unwrap(),
                position: f[4].parse().unwrap(),
                collision: f[9].parse().unwrap(),
            }
        })
        .collect()
}

/// The "done when": `eftb rollout --env driving/ring --policy random --episodes 3
/// --trace t.csv` writes a trace in which no two vehicles overlap.
#[test]
fn rollout_trace_has_one_row_per_step_and_vehicle_and_no_overlap() {
    let p = tmp("t.csv");
    let ps = p.to_str().unwrap();
    let (ok, out, err) = eftb(&[
        "rollout",
        "--env",
        "driving/ring",
        "--policy",
        "random",
        "--episodes",
        "3",
        "--trace",
        ps,
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("trace written"), "{out}");
    let rows = read_trace(&std::fs::read_to_string(&p).unwrap());
    assert_eq!(rows.len(), 3 * 3001 * 21);
    assert!(rows.iter().all(|r| r.kind == "agent" && r.collision == 0));
    // Group by (episode, step); a step number going down starts the next episode.
    let mut groups: Vec<Vec<&Row>> = Vec::new();
    let mut last = usize::MAX;
    for r in &rows {
        if r.step != last {
            groups.push(Vec::new());
            last = r.step;
        }
        groups.last_mut().unwrap().push(r);
    }
    assert_eq!(groups.len(), 3 * 3001);
    let (ring, len) = (300.0, 5.0);
    for g in &groups {
        assert_eq!(g.len(), 21);
        let mut by_lane: HashMap<usize, Vec<f64>> = HashMap::new();
        for r in g {
            assert!(r.vehicle < 21);
            by_lane.entry(r.lane).or_default().push(r.position);
        }
        for pos in by_lane.values_mut() {
            pos.sort_by(f64::total_cmp);
            for k in 0..pos.len() {
                if pos.len() < 2 {
                    break;
                }
                let d = (pos[(k + 1) % pos.len()] - pos[k]).rem_euclid(ring);
                assert!(
                    d >= len,
                    "two vehicles {d} m apart in one lane at step {}",
                    g[0].step
                );
            }
        }
    }

    // Humans show up with their kinds.
    let p2 = tmp("h.csv");
    let (ok, _, err) = eftb(&[
        "rollout",
        "--env",
        "driving/ring-humans",
        "--param",
        "horizon=20",
        "--param",
        "warmup_steps=10",
        "--episodes",
        "1",
        "--trace",
        p2.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let rows = read_trace(&std::fs::read_to_string(&p2).unwrap());
    let kinds: Vec<&str> = rows[..21].iter().map(|r| r.kind.as_str()).collect();
    assert_eq!(kinds.iter().filter(|k| **k == "agent").count(), 1);
    assert_eq!(kinds.iter().filter(|k| **k == "idm").count(), 10);
    assert_eq!(kinds.iter().filter(|k| **k == "lc").count(), 10);

    // --trace is for driving environments.
    let (ok, _, err) = eftb(&[
        "rollout",
        "--env",
        "toy/line",
        "--episodes",
        "1",
        "--trace",
        ps,
    ]);
    assert!(!ok);
    assert!(err.contains("driving"), "{err}");
}

#[test]
fn render_writes_svg_frames_and_an_animation() {
    let dir = tmp("render");
    let ds = dir.to_str().unwrap();
    let (ok, out, err) = eftb(&[
        "render",
        "--env",
        "driving/ring",
        "--seed",
        "1",
        "--steps",
        "20",
        "--every",
        "5",
        "--out",
        ds,
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("5 frames"), "{out}");
    for s in [0, 5, 10, 15, 20] {
        let f = std::fs::read_to_string(dir.join(format!("frame_{s:05}.svg"))).unwrap();
        assert!(f.starts_with("<svg"));
        assert_eq!(f.matches("<title>vehicle").count(), 21);
        assert!(f.contains(&format!("step {s}")));
    }
    let anim = std::fs::read_to_string(dir.join("ring.svg")).unwrap();
    assert_eq!(anim.matches("<animate ").count(), 5);
    assert_eq!(anim.matches("<title>vehicle").count(), 5 * 21);

    let (ok, _, err) = eftb(&["render", "--env", "toy/line", "--out", ds]);
    assert!(!ok);
    assert!(err.contains("driving"), "{err}");
}

/// `--trace` replays exactly the episodes `--out` reports, in order: one block of
/// `steps + 1` states per episode (its `steps` column), episode 0 the same as a one-episode run
/// with the same seed (so the same seed and the same policy stream), and later episodes others.
#[test]
fn trace_holds_the_episodes_of_out() {
    let run = |episodes: &str, name: &str| {
        let out = tmp(&format!("{name}.csv"));
        let trace = tmp(&format!("{name}_trace.csv"));
        let (ok, _, err) = eftb(&[
            "rollout",
            "--env",
            "driving/ring",
            "--param",
            "horizon=40",
            "--policy",
            "random",
            "--seed",
            "5",
            "--episodes",
            episodes,
            "--out",
            out.to_str().unwrap(),
            "--trace",
            trace.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        (
            std::fs::read_to_string(out).unwrap(),
            std::fs::read_to_string(trace).unwrap(),
        )
    };
    let (out, trace) = run("3", "match3");
    // Episodes of the trace: a step number going down starts the next one.
    let mut episodes: Vec<Vec<&str>> = Vec::new();
    let mut last = usize::MAX;
    for line in trace.lines().skip(1) {
        let step: usize = line.split(',').next().unwrap().parse().unwrap();
        if step < last {
            episodes.push(Vec::new());
        }
        last = step;
        episodes.last_mut().unwrap().push(line);
    }
    let steps: Vec<usize> = out
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(1) == Some("0"))
        .map(|l| l.split(',').nth(5).unwrap().parse().unwrap())
        .collect();
    assert_eq!(steps.len(), 3);
    assert_eq!(episodes.len(), 3);
    for (e, s) in episodes.iter().zip(&steps) {
        assert_eq!(e.len(), (s + 1) * 21);
    }
    let (out1, trace1) = run("1", "match1");
    let first: Vec<&str> = trace1.lines().skip(1).collect();
    assert_eq!(first, episodes[0]);
    let rows = |text: &str, ep: &str| -> Vec<String> {
        text.lines()
            .skip(1)
            .filter(|l| l.split(',').next() == Some(ep))
            .map(String::from)
            .collect()
    };
    assert_eq!(rows(&out1, "0"), rows(&out, "0"));
    assert_ne!(episodes[1], episodes[0]);
    assert_ne!(episodes[2], episodes[1]);
}

/// TD3's update runs its twin critics (and the actor step) side by side with rayon: the run is
/// the same bit for bit on one thread or two, and the same as before that change (the rows
/// below were written by the sequential update of commit c346311 with this command).
#[test]
fn eft_training_on_the_ring_is_the_same_on_one_and_two_threads_and_as_before() {
    let space = concat!(env!("CARGO_MANIFEST_DIR"), "/results/driving/space.json");
    let space = format!("@{space}");
    let run = |threads: &str| {
        let dir = tmp(&format!("threads{threads}"));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args([
                "train",
                "--env",
                "driving/ring",
                "--algo",
                "eft",
                "--episodes",
                "2",
                "--steps",
                "40",
                "--seed",
                "3",
                "--space",
                &space,
                "--config",
                "learning_starts=100",
                "--config",
                "batch_size=32",
                "--out",
                dir.to_str().unwrap(),
            ])
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let csv = std::fs::read_to_string(dir.join("train.csv")).unwrap();
        let ck = std::fs::read(dir.join("checkpoint.json")).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        (csv, ck)
    };
    let (one, ck1) = run("1");
    let (two, ck2) = run("2");
    assert_eq!(one, two, "train.csv differs between 1 and 2 threads");
    assert!(
        ck1 == ck2,
        "checkpoint.json differs between 1 and 2 threads"
    );
    let before = "\
episode,env_steps,mean_return,critic_loss,actor_loss,updates,default_return,focal_return,m_collisions,m_safety_interventions,m_lane_changes,m_failed_lane_changes,m_mean_speed
0,40,3.2844543,0.011058402,-0.05527059,36,3.3151371,3.8680022,0,0,76,62,0.2205086433319819
1,80,8.8880825,0.014836604,-0.10850232,40,9.013815,9.143916,0,0,73,80,0.5165062184844699
";
    // The matrix products' arithmetic is fixed by definition (one fused multiply-add chain per
    // element, `baselines/src/gemm.rs`), not by the CPU's kernel: these rows hold with FMA
    // hardware or without.
    assert_eq!(one, before, "the update's arithmetic changed");
}

/// `driving/ring-eftm` (issue 23): a policy trained with its one learning vehicle (v* drawn
/// from the scenario's own character space) evaluates in the paper's society of 21 agents,
/// with or without the humans beside them; a `driving/ring` checkpoint and a policy that reads
/// who acts are refused, naming the field.
#[test]
fn a_one_vehicle_ring_eftm_policy_evaluates_in_a_society_of_21() {
    let dir = tmp("eftm-train");
    let short = ["--param", "warmup_steps=5", "--param", "horizon=30"];
    let mut train = vec![
        "train",
        "--env",
        "driving/ring-eftm",
        "--algo",
        "eft",
        "--episodes",
        "2",
        "--seed",
        "1",
        "--config",
        "learning_starts=20",
        "--config",
        "batch_size=16",
        "--out",
        dir.to_str().unwrap(),
    ];
    train.extend(short);
    let (ok, _, err) = eftb(&train);
    assert!(ok, "{err}");
    let ck = dir.join("checkpoint.json");
    let ck_text = std::fs::read_to_string(&ck).unwrap();
    let v: serde_json::Value = serde_json::from_str(&ck_text).unwrap();
    // The scenario's own space: one box per v*, recorded in the checkpoint.
    assert_eq!(
        v["character_space"]["kind"], "union",
        "{}",
        v["character_space"]
    );
    assert_eq!(v["env"]["n_agents"], 1);
    for (label, society) in [
        ("humans", vec!["--param", "agents=21"]),
        (
            "agents only",
            vec![
                "--param",
                "agents=21",
                "--param",
                "idm_humans=0",
                "--param",
                "lc_humans=0",
            ],
        ),
    ] {
        let out = tmp(&format!("eftm-eval-{}.csv", label.replace(' ', "-")));
        let mut eval = vec![
            "eval",
            "--checkpoint",
            ck.to_str().unwrap(),
            "--env",
            "driving/ring-eftm",
            "--method",
            "policy",
            "--groups",
            "3",
            "--seeds",
            "2",
            "--out",
            out.to_str().unwrap(),
        ];
        eval.extend(short);
        eval.extend(society);
        let (ok, _, err) = eftb(&eval);
        assert!(ok, "{label}: {err}");
        let csv = std::fs::read_to_string(&out).unwrap();
        let agents: std::collections::HashSet<&str> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap())
            .collect();
        assert_eq!(agents.len(), 21, "{label}: one row per agent of 21\n{csv}");
    }
    let out = tmp("eftm-eval-nogroups.csv");
    let mut eval = vec![
        "eval",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--env",
        "driving/ring-eftm",
        "--param",
        "agents=21",
        "--method",
        "policy",
        "--seeds",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    eval.extend(short);
    let (ok, _, err) = eftb(&eval);
    // Trained on characters drawn per episode, the checkpoint holds no society: each of the 21
    // agents takes the scenario's default character.
    assert!(ok, "{err}");
    // Another ring length is not a population parameter: refused, named.
    let (ok, _, err) = eftb(&[
        "eval",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--env",
        "driving/ring-eftm",
        "--param",
        "agents=21",
        "--param",
        "length=400",
        "--method",
        "policy",
        "--groups",
        "2",
        "--seeds",
        "1",
        "--out",
        tmp("eftm-eval-len.csv").to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(err.contains("scenario parameter(s) length"), "{err}");
    assert!(!tmp("eftm-eval-len.csv").exists());

    // A driving/ring checkpoint into driving/ring-eftm: refused, naming the field.
    let ring = tmp("ring-train");
    let (ok, _, err) = eftb(&[
        "train",
        "--env",
        "driving/ring",
        "--algo",
        "eft",
        "--episodes",
        "1",
        "--steps",
        "10",
        "--seed",
        "0",
        "--param",
        "agents=1",
        "--config",
        "learning_starts=5",
        "--config",
        "batch_size=4",
        "--out",
        ring.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let out = tmp("eftm-eval-ring.csv");
    let (ok, _, err) = eftb(&[
        "eval",
        "--checkpoint",
        ring.join("checkpoint.json").to_str().unwrap(),
        "--env",
        "driving/ring-eftm",
        "--method",
        "policy",
        "--seeds",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(err.contains("scenario id"), "{err}");
    assert!(!out.exists());
    for d in [dir, ring] {
        let _ = std::fs::remove_dir_all(d);
    }
}
