//! Every flag of every `eftb` command, exercised once. The list of flags comes from clap's own
//! definition of the command line ([`eftb::cli::Cli`]), so a new flag without an example here
//! fails this test. Each command runs once with its required flags, then once per optional flag
//! added with an example value: it must exit 0 (or 2 with an error message for a value that is
//! meant to be refused), never panic (clap's definition/access mismatches panic at run time,
//! which is how `rollout --character` once broke unnoticed).

mod common;

use std::path::{Path, PathBuf};

use clap::CommandFactory;

fn eftb(args: &[String]) -> std::process::Output {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    common::run(&args, None, None)
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

struct Fixtures {
    dir: PathBuf,
}

impl Fixtures {
    fn new() -> Self {
        let dir = std::env::temp_dir().join(format!("eftb-flags-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let f = Self { dir };
        // A multi-character checkpoint on toy/line, and a plain TD3 one.
        for (algo, name) in [("eft", "eft"), ("td3", "td3")] {
            let out = eftb(&s(&[
                "train",
                "--env",
                "toy/line",
                "--algo",
                algo,
                "--episodes",
                "2",
                "--seed",
                "0",
                "--out",
                &f.p(name),
                "--config",
                "learning_starts=8",
                "--config",
                "batch_size=4",
            ]));
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        // A run `train --resume` can continue (the base `train` run's flags, checkpointed).
        let out = eftb(&s(&[
            "train",
            "--env",
            "toy/line",
            "--algo",
            "td3",
            "--episodes",
            "1",
            "--seed",
            "1",
            "--checkpoint-every",
            "1",
            "--out",
            &f.p("resumable"),
        ]));
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // A state and an actions file for replay.
        std::fs::write(
            f.dir.join("state.json"),
            r#"{"x":[0.0,0.5],"goal":[0.5,-0.5],"step":0}"#,
        )
        .unwrap();
        std::fs::write(
            f.dir.join("actions.csv"),
            "step,agent,discrete,a0\n0,0,0,0.5\n0,1,1,-0.5\n",
        )
        .unwrap();
        // A one-seed suite for `suite run`, `suite merge` and `report`.
        std::fs::write(
            f.dir.join("suite.toml"),
            r#"name = "flags"
[[experiment]]
name = "line"
env = "toy/line"
seeds = [0]
learners = ["eft", "td3"]
methods = ["fce"]
groups = [1]
[experiment.train]
episodes = 2
[experiment.train.config.eft]
learning_starts = 8
batch_size = 4
[experiment.train.config.td3]
learning_starts = 8
batch_size = 4
[experiment.eval]
seeds = 1
steps = 5
"#,
        )
        .unwrap();
        f
    }

    fn p(&self, name: &str) -> String {
        self.dir.join(name).to_str().unwrap().to_string()
    }

    fn ck(&self, name: &str) -> String {
        Path::new(&self.p(name))
            .join("checkpoint.json")
            .to_str()
            .unwrap()
            .to_string()
    }

    /// A run with the command's required flags.
    fn base(&self, cmd: &str) -> Vec<String> {
        let v: Vec<String> = match cmd {
            "envs" => s(&["envs"]),
            "algos" => s(&["algos"]),
            "rollout" => s(&["rollout", "--env", "toy/line", "--episodes", "2"]),
            "replay" => s(&[
                "replay",
                "--env",
                "toy/line",
                "--init",
                &self.p("state.json"),
                "--actions",
                &self.p("actions.csv"),
                "--out",
                &self.p("traj.csv"),
            ]),
            "render" => s(&["render", "--steps", "3", "--out", &self.p("render")]),
            "train" => s(&[
                "train",
                "--env",
                "toy/line",
                "--algo",
                "td3",
                "--episodes",
                "1",
                "--seed",
                "1",
                "--out",
                &self.p("train"),
            ]),
            "infer" => s(&[
                "infer",
                "--checkpoint",
                &self.ck("eft"),
                "--env",
                "toy/line",
                "--character",
                "0.5,0.5",
                "--steps",
                "5",
                "--iterations",
                "2",
                "--seed",
                "0",
                "--out",
                &self.p("infer.csv"),
            ]),
            "eval" => s(&[
                "eval",
                "--checkpoint",
                &self.ck("eft"),
                "--env",
                "toy/line",
                "--method",
                "fce",
                "--groups",
                "2",
                "--seeds",
                "2",
                "--out",
                &self.p("eval.csv"),
            ]),
            "suite run" => s(&[
                "suite",
                "run",
                &self.p("suite.toml"),
                "--out",
                &self.p("suite"),
                "--jobs",
                "1",
            ]),
            "suite merge" => s(&[
                "suite",
                "merge",
                &self.p("suite"),
                "--out",
                &self.p("merged"),
            ]),
            "report" => s(&["report", &self.p("suite")]),
            "diversity" => s(&[
                "diversity",
                "--checkpoint",
                &self.ck("eft"),
                "--env",
                "toy/line",
                "--placements",
                "2",
                "--steps",
                "5",
                "--out",
                &self.p("diversity"),
            ]),
            other => panic!("no base invocation for `eftb {other}`: add one to tests/flags.rs"),
        };
        v
    }

    /// An example for an optional flag: `(extra args, whether it must succeed)`. Flags in the
    /// extra args replace the base run's occurrence.
    fn example(&self, cmd: &str, flag: &str) -> Option<(Vec<String>, bool)> {
        let ok = |v: &[&str]| Some((s(v), true));
        match (cmd, flag) {
            ("envs", "filter") => ok(&["mpe"]),
            ("algos", "filter") => ok(&["td3"]),
            ("render", "params") => ok(&["--param", "agents=3"]),
            (_, "params") => ok(&["--param", "max_steps=5"]),
            ("rollout", "env") => ok(&["--env", "mpe/simple_spread"]),
            ("rollout", "policy") => ok(&["--policy", "zero"]),
            ("rollout", "episodes") | ("train", "episodes") => ok(&["--episodes", "3"]),
            ("rollout", "seed") | ("render", "seed") | ("eval", "seed") => ok(&["--seed", "7"]),
            ("rollout", "character") => ok(&["--character", "1,-0.2"]),
            ("rollout", "out") => ok(&["--out", &self.p("rollout.csv")]),
            ("rollout", "save_state") => {
                ok(&["--save-state", &format!("2:{}", self.p("state.json"))])
            }
            // --trace is for driving worlds: on toy/line it is a clear refusal.
            ("rollout", "trace") => Some((s(&["--trace", &self.p("trace.csv")]), false)),
            ("render", "env") => ok(&["--env", "driving/ring-single"]),
            ("render", "policy") => ok(&["--policy", "zero"]),
            ("render", "every") => ok(&["--every", "2"]),
            ("render", "frame_seconds") => ok(&["--frame-seconds", "0.2"]),
            // --frames replaces the base run's --episodes (both at once are refused).
            ("train", "frames") => ok(&["--frames", "30", "--episodes"]),
            ("train", "steps") => ok(&["--steps", "5"]),
            ("train", "space") => ok(&["--space", r#"{"kind":"box","low":[0,0],"high":[1,1]}"#]),
            ("train", "groups") => ok(&["--groups", "2"]),
            ("train", "config") => ok(&["--config", "tau=0.01"]),
            ("train", "relabel") => Some((s(&["--relabel", "0.5"]), false)), // td3: refused
            ("train", "checkpoint_every") => ok(&["--checkpoint-every", "1"]),
            ("train", "eval_every") => ok(&["--eval-every", "1"]),
            ("train", "eval_episodes") => ok(&["--eval-every", "1", "--eval-episodes", "2"]),
            // Required unless --resume gives them: given again, they must agree with the run.
            ("train", "env") => ok(&["--env", "toy/line"]),
            ("train", "algo") => ok(&["--algo", "eft"]),
            ("train", "seed") => ok(&["--seed", "2"]),
            ("train", "out") => ok(&["--out", &self.p("train_out")]),
            // Continue the fixture's resumable run (the base's flags agree with it) for one
            // more episode.
            ("train", "resume") => ok(&[
                "--resume",
                &self.p("resumable"),
                "--out",
                &self.p("resumable"),
                "--episodes",
                "2",
            ]),
            ("infer", "noise") => ok(&["--noise", "0.05"]),
            // The base eval runs --method fce, which does not observe: --noise is refused there
            // (it would change nothing); `proposed` with noise runs in tests/suite.rs.
            ("eval", "noise") => Some((s(&["--noise", "0.05"]), false)),
            ("infer", "agent") => ok(&["--agent", "0"]),
            ("infer", "lr") => ok(&["--lr", "0.05"]),
            ("infer", "sigma") => ok(&["--sigma", "0.3"]),
            ("infer", "likelihood") => ok(&["--likelihood", "eiv", "--noise", "0.05"]),
            ("eval", "likelihood") => ok(&["--likelihood", "eiv"]),
            ("infer", "discrete_weight") => ok(&["--discrete-weight", "0"]),
            ("infer", "discrete_likelihood") | ("eval", "discrete_likelihood") => {
                ok(&["--discrete-likelihood", "categorical"])
            }
            ("infer", "restarts") | ("eval", "restarts") => ok(&["--restarts", "2"]),
            ("infer", "converge_l1") => ok(&["--converge-l1", "0.01"]),
            // A union searched (two starts, one per box) beyond the training space.
            ("infer", "space") => ok(&[
                "--space",
                r#"{"kind":"union","boxes":[{"low":[0,0],"high":[0.4,2]},{"low":[0.6,0],"high":[1.2,2]}]}"#,
            ]),
            ("eval", "steps") | ("render", "steps") | ("diversity", "steps") => {
                ok(&["--steps", "4"])
            }
            // A toy/line checkpoint on the base render's driving ring is refused by name; a
            // trained MPE policy renders in tests/render_cli.rs.
            ("render", "checkpoint") => Some((s(&["--checkpoint", &self.ck("td3")]), false)),
            // The society's flags need --checkpoint: without one (the base), each is refused by
            // name; with an EFT checkpoint they run in tests/render_cli.rs.
            ("render", "method") => Some((s(&["--method", "proposed"]), false)),
            ("render", "groups") => Some((s(&["--groups", "2"]), false)),
            ("render", "thinkers") => Some((s(&["--thinkers", "all"]), false)),
            ("render", "observe_steps") => Some((s(&["--observe-steps", "5"]), false)),
            ("render", "iterations") => Some((s(&["--iterations", "3"]), false)),
            ("render", "imagination") => Some((s(&["--imagination", "kinematic"]), false)),
            ("render", "format") => ok(&["--format", "png"]),
            ("diversity", "characters") => ok(&["--characters", "[[0.2, 0.4], [0.8, 0.9]]"]),
            ("diversity", "placements") => ok(&["--placements", "3"]),
            ("diversity", "seed") => ok(&["--seed", "7"]),
            ("eval", "groups") => ok(&["--groups", "1"]),
            ("eval", "thinkers") => ok(&["--thinkers", "all"]),
            ("eval", "observe_steps") => ok(&["--observe-steps", "5"]),
            ("eval", "iterations") => ok(&["--iterations", "3"]),
            // kinematic imagination is the driving world's: toy/line refuses it clearly.
            ("eval", "imagination") => Some((s(&["--imagination", "kinematic"]), false)),
            ("eval", "without_checkpoint") => Some((
                s(&[
                    "--without-checkpoint",
                    &self.ck("td3"),
                    "--method",
                    "without",
                ]),
                true,
            )),
            // Boolean flags come with `--jobs 1` so that the last word is a value.
            ("suite run", "jobs") => ok(&["--jobs", "2"]),
            ("suite run", "shard") => ok(&["--shard", "0/2"]),
            ("suite run", "dry_run") => ok(&["--dry-run", "--jobs", "1"]),
            ("suite run", "force") => ok(&["--force", "--jobs", "1"]),
            ("suite run", "no_report") => ok(&["--no-report", "--jobs", "1"]),
            ("report", "out") => ok(&["--out", &self.p("report")]),
            ("report", "format") => ok(&["--format", "marl-eval"]),
            ("report", "converge_l1") => ok(&["--converge-l1", "0.05"]),
            _ => None,
        }
    }
}

#[test]
fn every_flag_of_every_command_runs_without_panicking() {
    let f = Fixtures::new();
    let cli = eftb::cli::Cli::command();
    cli.clone().debug_assert();
    let mut missing = Vec::new();
    let mut runs = 0;
    // Commands with subcommands (`suite run`, `suite merge`) count as commands of their own.
    let mut commands = Vec::new();
    for sub in cli.get_subcommands() {
        if sub.has_subcommands() {
            for inner in sub.get_subcommands().filter(|c| c.get_name() != "help") {
                commands.push((format!("{} {}", sub.get_name(), inner.get_name()), inner));
            }
        } else {
            commands.push((sub.get_name().to_string(), sub));
        }
    }
    for (name, sub) in commands {
        let base = f.base(&name);
        let out = eftb(&base);
        assert!(
            out.status.success(),
            "eftb {name} (required flags only): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        runs += 1;
        for arg in sub.get_arguments() {
            let id = arg.get_id().as_str().to_string();
            if id == "help" || id == "version" || arg.is_required_set() {
                continue;
            }
            // A required flag of the base given again with another value is covered too.
            let Some((extra, must_pass)) = f.example(&name, &id) else {
                missing.push(format!("{name} {id}"));
                continue;
            };
            let mut args = base.clone();
            // A flag of the example replaces the base run's occurrence; a trailing bare flag
            // (`--episodes` after `--frames 30`) only removes it.
            let mut extra = extra;
            let drop_only = extra.last().filter(|l| l.starts_with("--")).cloned();
            if drop_only.is_some() {
                extra.pop();
            }
            for flag in extra
                .iter()
                .filter(|a| a.starts_with("--"))
                .chain(drop_only.iter())
            {
                if let Some(i) = args.iter().position(|a| a == flag) {
                    args.drain(i..i + 2);
                }
            }
            let flag = extra
                .first()
                .map_or(String::new(), |a| a.trim_start_matches('-').to_string());
            args.extend(extra);
            let out = eftb(&args);
            runs += 1;
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!err.contains("panicked"), "eftb {args:?} panicked: {err}");
            match (out.status.code(), must_pass) {
                (Some(0), true) => {}
                // A refusal names the flag it refuses (`--relabel`, or its key `relabel`).
                (Some(2), false) => {
                    assert!(
                        err.contains("error") && err.contains(&flag),
                        "{args:?}: the refusal does not name {flag}: {err}"
                    )
                }
                (c, _) => {
                    panic!("eftb {args:?} exited with {c:?} (expected success: {must_pass}): {err}")
                }
            }
        }
    }
    assert!(
        missing.is_empty(),
        "flags with no example in tests/flags.rs: {}",
        missing.join(", ")
    );
    eprintln!("flags: {runs} runs");
    let _ = std::fs::remove_dir_all(&f.dir);
}
