//! `eftb render` on the MPE scenarios and with a trained checkpoint: a policy trained on
//! `mpe/simple_spread` by `eftb train` is drawn by `eftb render --checkpoint`, and every frame's
//! circles sit where that policy's own rollout (the same seed, through the library) put each
//! agent and landmark; all three MPE scenarios draw with mpe2's colours; bad flags are refused
//! by name.

mod common;

use eftb::checkpoint::{Checkpoint, FREE_PARAMS};
use eftb_api::{Action, Env, EnvError};
use eftb_baselines::runner::{run_episode, EpisodeAgent, PolicyAgent, StepView, TransitionView};

fn ok(args: &[&str]) -> String {
    let (good, out, err) = common::eftb(args);
    assert!(good, "eftb {args:?}: {err}");
    out
}

/// `(name, x, y)` of every circle of one frame, from its `data-` attributes.
fn circles(svg: &str) -> Vec<(String, f64, f64)> {
    svg.split("<circle ")
        .skip(1)
        .map(|c| {
            let attr = |k: &str| {
                let at = c.find(&format!("{k}=\"")).unwrap() + k.len() + 2;
                c[at..at + c[at..].find('"').unwrap()].to_string()
            };
            (
                attr("data-name"),
                attr("data-x").parse().unwrap(),
                attr("data-y").parse().unwrap(),
            )
        })
        .collect()
}

/// Records every entity's position before the first action and after every step.
struct Recorder<'a> {
    inner: PolicyAgent<'a>,
    frames: Vec<Vec<[f64; 2]>>,
}

fn positions(env: &dyn Env) -> Vec<[f64; 2]> {
    let s = env.state();
    let mut out = Vec::new();
    for key in ["agents", "landmarks"] {
        for e in s[key].as_array().unwrap() {
            out.push([e["pos"][0].as_f64().unwrap(), e["pos"][1].as_f64().unwrap()]);
        }
    }
    out
}

impl EpisodeAgent for Recorder<'_> {
    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        if view.step == 0 {
            self.frames.push(positions(view.env));
        }
        self.inner.act(view, actions)
    }

    fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
        self.inner.transition(view)?;
        self.frames.push(positions(view.env));
        Ok(())
    }
}

#[test]
fn a_trained_mpe_policy_is_drawn_where_its_rollout_puts_every_entity() {
    let dir = common::tmp("render", "spread");
    let _ = std::fs::remove_dir_all(&dir);
    let run = dir.join("run");
    let run_s = run.to_str().unwrap();
    ok(&[
        "train",
        "--algo",
        "mappo",
        "--env",
        "mpe/simple_spread",
        "--episodes",
        "64",
        "--seed",
        "2",
        "--config",
        "n_envs=8",
        "--out",
        run_s,
    ]);
    let ck_path = run.join("checkpoint.json");
    let frames_dir = dir.join("frames");
    let out = ok(&[
        "render",
        "--env",
        "mpe/simple_spread",
        "--checkpoint",
        ck_path.to_str().unwrap(),
        "--seed",
        "7",
        "--steps",
        "25",
        "--out",
        frames_dir.to_str().unwrap(),
    ]);
    assert!(out.contains("26 frames"), "{out}");
    // The same episode through the library: the checkpoint's policy, seed 7.
    let mut env = eftb::registry::make("mpe/simple_spread", &Default::default()).unwrap();
    let ck = Checkpoint::load(&ck_path).unwrap();
    let policy = ck.policy_for(env.spec(), FREE_PARAMS).unwrap();
    let chars: Vec<Vec<f32>> = env
        .spec()
        .agents
        .iter()
        .map(|a| a.default_character.clone())
        .collect();
    let mut rec = Recorder {
        inner: PolicyAgent::new(policy.as_ref()),
        frames: Vec::new(),
    };
    run_episode(env.as_mut(), 7, 25, &chars, &mut rec).unwrap();
    assert_eq!(rec.frames.len(), 26);
    let mut moved = 0.0;
    for (t, want) in rec.frames.iter().enumerate() {
        let svg = std::fs::read_to_string(frames_dir.join(format!("frame_{t:05}.svg"))).unwrap();
        let got = circles(&svg);
        assert_eq!(got.len(), 6, "3 agents and 3 landmarks in frame {t}");
        for (k, (name, x, y)) in got.iter().enumerate() {
            let expect = if k < 3 {
                format!("agent_{k}")
            } else {
                format!("landmark_{}", k - 3)
            };
            assert_eq!(name, &expect);
            assert!(
                (x - want[k][0]).abs() < 1e-9 && (y - want[k][1]).abs() < 1e-9,
                "frame {t}, {name}: drawn at ({x}, {y}), the rollout has {:?}",
                want[k]
            );
        }
        for (now, first) in want.iter().zip(&rec.frames[0]).take(3) {
            moved += (now[0] - first[0]).abs() + (now[1] - first[1]).abs();
        }
    }
    assert!(moved > 0.0, "the agents move");
    let anim = std::fs::read_to_string(frames_dir.join("episode.svg")).unwrap();
    assert_eq!(anim.matches("<animate ").count(), 26);
}

#[test]
fn every_mpe_scenario_draws_with_mpe2_colours_and_bad_flags_are_refused() {
    let dir = common::tmp("render", "scenarios");
    // mpe2's `entity.color * 200`: spread agents blue; adversary red; tag's good agents green.
    for (env, colours) in [
        ("mpe/simple_spread", vec!["rgb(70,70,170)", "rgb(50,50,50)"]),
        (
            "mpe/simple_adversary",
            vec![
                "rgb(170,70,70)",
                "rgb(70,70,170)",
                "rgb(30,130,30)",
                "rgb(30,30,30)",
            ],
        ),
        (
            "mpe/simple_tag",
            vec!["rgb(170,70,70)", "rgb(70,170,70)", "rgb(50,50,50)"],
        ),
    ] {
        let out = dir.join(env.replace('/', "_"));
        ok(&[
            "render",
            "--env",
            env,
            "--policy",
            "zero",
            "--steps",
            "3",
            "--out",
            out.to_str().unwrap(),
        ]);
        let svg = std::fs::read_to_string(out.join("frame_00003.svg")).unwrap();
        for c in colours {
            assert!(svg.contains(&format!("fill=\"{c}\"")), "{env}: no {c}");
        }
    }
    let refused = |args: &[&str], want: &[&str]| {
        let (good, _, err) = common::eftb(args);
        assert!(!good, "{args:?} was accepted");
        for w in want {
            assert!(err.contains(w), "{args:?}: {err}");
        }
    };
    let x = dir.join("x");
    let x = x.to_str().unwrap();
    refused(
        &["render", "--env", "toy/line", "--out", x],
        &["toy/line", "offers no pictures"],
    );
    refused(
        &[
            "render",
            "--env",
            "mpe/simple_tag",
            "--steps",
            "0",
            "--out",
            x,
        ],
        &["--steps"],
    );
    refused(
        &[
            "render",
            "--env",
            "mpe/simple_tag",
            "--checkpoint",
            "/nonexistent/checkpoint.json",
            "--out",
            x,
        ],
        &["/nonexistent/checkpoint.json"],
    );
}
