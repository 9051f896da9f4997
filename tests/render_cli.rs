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
    // The same episode through the library: the checkpoint's policy on the episode of the
    // first society of `eftb eval --seed 7`.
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
    let episode_seed = eftb::eft::think::EvalSeeds::of(7, 0).episode;
    run_episode(env.as_mut(), episode_seed, 25, &chars, &mut rec).unwrap();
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

    // PNG frames of the same episode: at each drawn circle's centre, the pixel has the
    // circle's colour (the agents' mpe2 blue, the landmarks' grey).
    // Every 5th step of the same episode, in `format`, into `dir/<format>`.
    let every_fifth = |format: &str| {
        let out_dir = dir.join(format);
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
            "--every",
            "5",
            "--format",
            format,
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        (out_dir, out)
    };
    let (png_dir, out) = every_fifth("png");
    assert!(out.contains("6 frames"), "{out}");
    let mut checked = 0;
    for t in [0, 5, 25] {
        let svg = std::fs::read_to_string(frames_dir.join(format!("frame_{t:05}.svg"))).unwrap();
        let png =
            resvg::tiny_skia::Pixmap::load_png(png_dir.join(format!("frame_{t:05}.png"))).unwrap();
        for c in svg.split("<circle ").skip(1) {
            let attr = |k: &str| {
                let at = c
                    .find(&format!(" {k}=\""))
                    .map(|i| i + k.len() + 3)
                    .unwrap_or_else(|| c.find(&format!("{k}=\"")).unwrap() + k.len() + 2);
                c[at..at + c[at..].find('"').unwrap()].to_string()
            };
            let (cx, cy) = (
                attr("cx").parse::<f64>().unwrap(),
                attr("cy").parse::<f64>().unwrap(),
            );
            let fill = attr("fill");
            let rgb: Vec<u8> = fill
                .trim_start_matches("rgb(")
                .trim_end_matches(')')
                .split(',')
                .map(|v| v.parse().unwrap())
                .collect();
            let px = png.pixel(cx.round() as u32, cy.round() as u32).unwrap();
            // Where circles (or their outlines) overlap, the pixel is not checked.
            let top = svg
                .split("<circle ")
                .skip(1)
                .filter(|o| {
                    let ox: f64 = o
                        .split("cx=\"")
                        .nth(1)
                        .unwrap()
                        .split('"')
                        .next()
                        .unwrap()
                        .parse()
                        .unwrap();
                    let oy: f64 = o
                        .split("cy=\"")
                        .nth(1)
                        .unwrap()
                        .split('"')
                        .next()
                        .unwrap()
                        .parse()
                        .unwrap();
                    let r: f64 = o
                        .split(" r=\"")
                        .nth(1)
                        .unwrap()
                        .split('"')
                        .next()
                        .unwrap()
                        .parse()
                        .unwrap();
                    (ox - cx).powi(2) + (oy - cy).powi(2) < (r + 3.0).powi(2)
                })
                .count();
            if top == 1 {
                checked += 1;
                assert_eq!(
                    (px.red(), px.green(), px.blue()),
                    (rgb[0], rgb[1], rgb[2]),
                    "frame {t}: the pixel at ({cx}, {cy}) is not the circle's {fill}"
                );
            }
        }
    }
    assert!(checked >= 9, "only {checked} of 18 circles stood alone");
    // An animated GIF of the same frames.
    let (gif_dir, _) = every_fifth("gif");
    let bytes = std::fs::read(gif_dir.join("episode.gif")).unwrap();
    let mut dec = gif::DecodeOptions::new()
        .read_info(bytes.as_slice())
        .unwrap();
    let mut n = 0;
    while dec.read_next_frame().unwrap().is_some() {
        n += 1;
    }
    assert_eq!(n, 6, "one GIF frame per drawn step");
    // A thinking method needs a character-conditioned checkpoint: MAPPO's is refused by name.
    let (good, _, err) = common::eftb(&[
        "render",
        "--env",
        "mpe/simple_spread",
        "--checkpoint",
        ck_path.to_str().unwrap(),
        "--method",
        "oracle",
        "--groups",
        "2",
        "--out",
        dir.join("refused").to_str().unwrap(),
    ]);
    assert!(!good);
    assert!(
        err.contains("--method oracle needs a character-conditioned checkpoint"),
        "{err}"
    );
}

/// The mean return of all agents and the thinker's return that `eftb render` prints, and the
/// same two from `eftb eval`'s CSV of the same society (seed 0 of `--seed`), to 2 decimals.
fn returns_of(render_out: &str, eval_csv: &str) -> ((String, String), (String, String)) {
    let printed = |key: &str| {
        render_out
            .lines()
            .find(|l| l.contains(key))
            .unwrap_or_else(|| panic!("no `{key}` in {render_out}"))
            .rsplit(' ')
            .next()
            .unwrap()
            .to_string()
    };
    let rows: Vec<(String, f64)> = eval_csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[3].to_string(), f[4].parse().unwrap())
        })
        .collect();
    let all = rows.iter().map(|r| r.1).sum::<f64>() / rows.len() as f64;
    let thinkers: Vec<f64> = rows
        .iter()
        .filter(|r| r.0 != "policy")
        .map(|r| r.1)
        .collect();
    let thinker = thinkers.iter().sum::<f64>() / thinkers.len() as f64;
    (
        (
            printed("mean return of all"),
            printed("return of the thinker"),
        ),
        (format!("{all:.2}"), format!("{thinker:.2}")),
    )
}

#[test]
fn an_eft_method_is_drawn_on_the_episode_eval_scores() {
    let dir = common::tmp("render", "eft");
    let _ = std::fs::remove_dir_all(&dir);
    let run = dir.join("run");
    ok(&[
        "train",
        "--algo",
        "eft",
        "--env",
        "mpe/simple_adversary",
        "--episodes",
        "2",
        "--steps",
        "10",
        "--seed",
        "1",
        "--out",
        run.to_str().unwrap(),
    ]);
    let ck = run.join("checkpoint.json");
    let ck = ck.to_str().unwrap();
    let society = [
        "--groups",
        "2",
        "--seed",
        "3",
        "--steps",
        "25",
        "--observe-steps",
        "20",
        "--iterations",
        "10",
    ];
    for (method, thinkers) in [("proposed", "one"), ("oracle", "all"), ("fce", "one")] {
        let out_dir = dir.join(method);
        let mut args = vec![
            "render",
            "--env",
            "mpe/simple_adversary",
            "--checkpoint",
            ck,
            "--method",
            method,
            "--thinkers",
            thinkers,
            "--out",
            out_dir.to_str().unwrap(),
        ];
        args.extend(society);
        let out = ok(&args);
        let csv = dir.join(format!("{method}.csv"));
        let mut eval = vec![
            "eval",
            "--env",
            "mpe/simple_adversary",
            "--checkpoint",
            ck,
            "--method",
            method,
            "--thinkers",
            thinkers,
            "--seeds",
            "1",
            "--out",
            csv.to_str().unwrap(),
        ];
        eval.extend(society);
        ok(&eval);
        let (drawn, scored) = returns_of(&out, &std::fs::read_to_string(&csv).unwrap());
        assert_eq!(
            drawn, scored,
            "{method}: render drew another episode than eval scored"
        );
        let frame = std::fs::read_to_string(out_dir.join("frame_00025.svg")).unwrap();
        // The thinker is starred, every agent outlined in its group's colour, and the panel
        // gives the groups' characters.
        assert!(frame.contains(">0*</text>"), "{method}");
        assert_eq!(frame.contains(">1*</text>"), thinkers == "all", "{method}");
        assert_eq!(
            frame.matches(r#"stroke-width="3""#).count(),
            3,
            "{method}: 3 agents marked"
        );
        assert!(frame.contains("group 0: c = ("), "{method}");
        assert_eq!(
            frame.contains("inferred by the thinker"),
            method == "proposed",
            "{method}: only proposed infers"
        );
        assert!(out_dir.join("episode.svg").is_file());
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
        &[
            "render",
            "--env",
            "mpe/simple_adversary",
            "--method",
            "proposed",
            "--groups",
            "2",
            "--out",
            x,
        ],
        &["--method proposed", "--checkpoint"],
    );
    refused(
        &[
            "render",
            "--env",
            "mpe/simple_adversary",
            "--checkpoint",
            ck,
            "--method",
            "proposed",
            "--out",
            x,
        ],
        &["--method proposed needs --groups"],
    );
    refused(
        &[
            "render",
            "--env",
            "mpe/simple_adversary",
            "--checkpoint",
            ck,
            "--method",
            "guess",
            "--out",
            x,
        ],
        &["--method", "proposed, fce, without, oracle, policy"],
    );
    refused(
        &[
            "render",
            "--env",
            "mpe/simple_adversary",
            "--checkpoint",
            ck,
            "--format",
            "bmp",
            "--out",
            x,
        ],
        &["--format", "svg, png, gif"],
    );
    refused(
        &[
            "render",
            "--env",
            "mpe/simple_spread",
            "--checkpoint",
            ck,
            "--out",
            x,
        ],
        &["--checkpoint", "mpe/simple_adversary"],
    );
    assert!(
        !std::path::Path::new(x).exists(),
        "a refused render writes nothing"
    );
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
