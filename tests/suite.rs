//! Suites: parsing errors, expansion, the resumable parallel runner, shards and merge, and a
//! `kill -9` of a real `eftb suite run` in the middle of a suite.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use eftb::suite::plan::{expand, Job};
use eftb::suite::shard::shard;
use eftb::suite::{run_suite, run_suite_with, Options, State, Suite};

/// A small suite on toy/line: every learner and method, two seeds, two societies.
const TOY: &str = r#"
name = "toy"

[[experiment]]
name = "line"
env = "toy/line"
seeds = [0, 1]
learners = ["eft", "td3"]
methods = ["proposed", "fce", "without", "oracle"]
groups = [1, 2]

[experiment.train]
episodes = 4
steps = 10

[experiment.train.config.eft]
learning_starts = 20
random_transitions = 20
batch_size = 16
hidden = [8]

[experiment.train.config.td3]
learning_starts = 20
random_transitions = 20
batch_size = 16
hidden = [8]

[experiment.eval]
seeds = 2
steps = 10
observe_steps = 10
iterations = 5
noise = [0.0, 0.1]

[experiment.infer]
characters = [[0.5, 0.2]]
steps = [10]
iterations = 5
"#;

/// The 1-based line of the first `needle` in `text`.
fn line(text: &str, needle: &str) -> usize {
    text[..text.find(needle).unwrap()].matches('\n').count() + 1
}

fn parse(text: &str) -> Result<Suite, String> {
    Suite::parse(Path::new("s.toml"), text).map_err(|e| e.to_string())
}

fn opts(jobs: usize) -> Options {
    Options {
        jobs,
        shard: None,
        dry_run: false,
        force: false,
        quiet: true,
    }
}

fn fresh(tag: &str) -> PathBuf {
    let d = common::tmp("suite", tag);
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Every file under `dir/runs` that holds results (not timings), by relative path.
fn result_files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let runs = dir.join("runs");
    for e in std::fs::read_dir(&runs).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        assert!(!name.starts_with('.'), "leftover {name}");
        for f in std::fs::read_dir(e.path()).unwrap().flatten() {
            let fname = f.file_name().to_string_lossy().into_owned();
            if fname.ends_with(".csv") || fname == "checkpoint.json" || fname == "run.json" {
                out.insert(format!("{name}/{fname}"), std::fs::read(f.path()).unwrap());
            }
        }
    }
    out
}

#[test]
fn errors_name_file_line_key_and_allowed() {
    let bad_key = TOY.replace("episodes = 4", "episodes = 4\nepochs = 3");
    let e = parse(&bad_key).unwrap_err();
    let at = format!("line {}", line(&bad_key, "epochs"));
    assert!(
        e.contains("s.toml") && e.contains(&at) && e.contains("epochs"),
        "{e}"
    );
    assert!(e.contains("episodes"), "lists the allowed keys: {e}");

    let e = parse(&TOY.replace("toy/line", "toy/nowhere")).unwrap_err();
    assert!(e.starts_with("s.toml:6: `env`"), "{e}");
    assert!(
        e.contains("unknown environment") && e.contains("mpe/simple_spread"),
        "{e}"
    );

    let e = parse(&TOY.replace(r#""eft", "td3""#, r#""eft", "ppo9""#)).unwrap_err();
    assert!(
        e.starts_with("s.toml:8: `learners`") && e.contains("allowed: eft, td3"),
        "{e}"
    );

    let e = parse(&TOY.replace("learning_starts = 20\nrandom_transitions = 20\nbatch_size = 16\nhidden = [8]\n\n[experiment.train.config.td3]", "tau = 7.0\n\n[experiment.train.config.td3]")).unwrap_err();
    assert!(
        e.contains("train.config.eft") && e.contains("tau"),
        "a value out of range: {e}"
    );

    let e = parse(&TOY.replace(r#""oracle""#, r#""psychic""#)).unwrap_err();
    assert!(
        e.contains("`methods`") && e.contains("proposed, fce, without, oracle"),
        "{e}"
    );

    let e = parse(&TOY.replace("groups = [1, 2]", "groups = [1, 3]")).unwrap_err();
    assert!(
        e.starts_with("s.toml:10: `groups`") && e.contains("allowed 1..=2"),
        "{e}"
    );

    let e = parse(&TOY.replace("noise = [0.0, 0.1]", "noise = [-0.1]")).unwrap_err();
    assert!(e.contains("`eval.noise`") && e.contains(">= 0"), "{e}");

    let e = parse(&TOY.replace(
        "batch_size = 16\nhidden = [8]\n\n[experiment.train.config.td3]",
        "batch_sz = 16\n\n[experiment.train.config.td3]",
    ))
    .unwrap_err();
    assert!(
        e.contains("train.config.eft") && e.contains("batch_sz") && e.contains("batch_size"),
        "{e}"
    );

    let e = parse(&TOY.replace("name = \"line\"", "name = \"line\"\nfoo = 1")).unwrap_err();
    assert!(e.contains("foo") && e.contains("line 6"), "{e}");

    let e = parse(&TOY.replace("characters = [[0.5, 0.2]]", "characters = [[0.5]]")).unwrap_err();
    assert!(
        e.contains("`infer.characters`") && e.contains("K = 2"),
        "{e}"
    );

    let e = parse(&TOY.replace("imagination", "x").replace(
        "[experiment.eval]",
        "[experiment.eval]\nimagination = \"kinematic\"",
    ))
    .unwrap_err();
    assert!(
        e.contains("`eval.imagination`") && e.contains("driving"),
        "{e}"
    );

    // Published numbers: a method of the experiment, one value per n of `groups`.
    let with_paper = |table: &str| {
        TOY.replace(
            "[experiment.train]",
            &format!("{table}\n\n[experiment.train]"),
        )
    };
    let ok = parse(&with_paper("[experiment.paper]\nproposed = [1.0, 2.0]"));
    assert!(ok.is_ok(), "{:?}", ok.err());
    let e = parse(&with_paper("[experiment.paper]\npsychic = [1.0, 2.0]")).unwrap_err();
    assert!(
        e.contains("`experiment.paper.psychic`")
            && e.contains("not a method")
            && e.contains("proposed"),
        "{e}"
    );
    let e = parse(&with_paper("[experiment.paper]\nproposed = [1.0]")).unwrap_err();
    assert!(
        e.contains("`experiment.paper.proposed`") && e.contains("one per n of groups (2"),
        "{e}"
    );

    // The command line says the same, and runs nothing.
    let f = common::tmp("suite", "bad.toml");
    std::fs::write(&f, TOY.replace("toy/line", "toy/nowhere")).unwrap();
    let out = fresh("bad-out");
    let (ok, _, err) = common::eftb(&[
        "suite",
        "run",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("bad.toml:6: `env`"), "{err}");
    assert!(!out.exists(), "nothing was written for a bad suite");
}

#[test]
fn a_learner_config_may_name_a_preset_and_override_its_keys() {
    let with = |eft: &str| {
        TOY.replace(
            "learning_starts = 20\nrandom_transitions = 20\nbatch_size = 16\nhidden = [8]\n\n[experiment.train.config.td3]",
            &format!("{eft}\n\n[experiment.train.config.td3]"),
        )
    };
    let s = parse(&with("preset = \"eftm-td3\"\nhidden = [8]")).unwrap();
    let config = expand(&s)
        .into_iter()
        .find_map(|r| match r.job {
            Job::Train { algo, config, .. } if algo == "eft" => config,
            _ => None,
        })
        .expect("the eft training run has a configuration");
    let v: serde_json::Value = serde_json::from_str(&config).unwrap();
    // The preset's keys, the table's own key over the preset's, and no `preset` key left.
    assert_eq!(v["replay"], "prioritized", "{v}");
    assert_eq!(v["learning_starts"], 30_000, "{v}");
    assert_eq!(v["hidden"], serde_json::json!([8]), "{v}");
    assert!(v.get("preset").is_none(), "{v}");

    let e = parse(&with("preset = \"nope\"")).unwrap_err();
    assert!(
        e.contains("train.config.eft") && e.contains("nope") && e.contains("eftm-td3"),
        "{e}"
    );
    let e = parse(&with("preset = 3")).unwrap_err();
    assert!(
        e.contains("train.config.eft") && e.contains("preset"),
        "{e}"
    );
    // The preset's values are checked like the table's: an override out of range is refused.
    let e = parse(&with("preset = \"eftm-td3\"\nper_alpha = 2.0")).unwrap_err();
    assert!(e.contains("per_alpha"), "{e}");
}

#[test]
fn evaluation_societies_may_take_other_parameters_than_training() {
    // Trained as one learning vehicle among humans, evaluated as a society of 3 agents.
    let text = r#"
name = "eftm"

[[experiment]]
name = "one"
env = "driving/ring-eftm"
params = { agents = 1, horizon = 20, warmup_steps = 5 }
seeds = [0]
learners = ["eft"]
methods = ["fce"]
groups = [2, 3]

[experiment.train]
episodes = 1

[experiment.eval]
seeds = 1
params = { agents = 3, idm_humans = 0 }
"#;
    let s = parse(text).unwrap();
    let runs = expand(&s);
    let p = |r: &eftb::suite::plan::Run, k: &str| {
        r.params
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.clone())
    };
    let train = runs.iter().find(|r| r.kind() == "train").unwrap();
    assert_eq!(p(train, "agents").as_deref(), Some("1"));
    assert_eq!(p(train, "idm_humans"), None);
    let evals: Vec<_> = runs.iter().filter(|r| r.kind() == "eval").collect();
    assert_eq!(evals.len(), 2);
    for r in evals {
        assert_eq!(p(r, "agents").as_deref(), Some("3"), "{}", r.id);
        assert_eq!(p(r, "idm_humans").as_deref(), Some("0"), "{}", r.id);
        // The experiment's other parameters stay.
        assert_eq!(p(r, "horizon").as_deref(), Some("20"), "{}", r.id);
    }
    // Without eval.params the societies have the training's one agent: n = 2 is refused.
    let e = parse(&text.replace("params = { agents = 3, idm_humans = 0 }\n", "")).unwrap_err();
    assert!(e.contains("`groups`") && e.contains("allowed 1..=1"), "{e}");
    // A bad evaluation parameter is named.
    let e = parse(&text.replace("agents = 3,", "agents = 0,")).unwrap_err();
    assert!(e.contains("eval.params"), "{e}");
    let e = parse(&text.replace("idm_humans = 0", "idm_humans = [0]")).unwrap_err();
    assert!(e.contains("eval.params.idm_humans"), "{e}");
}

#[test]
fn unwritable_output_is_an_error_before_any_run() {
    let s = parse(TOY).unwrap();
    let blocker = common::tmp("suite", "a-file");
    std::fs::write(&blocker, b"x").unwrap();
    let e = run_suite(&s, &blocker.join("out"), &opts(1)).unwrap_err();
    assert!(format!("{e:#}").contains("cannot create"), "{e:#}");
}

#[test]
fn expansion_follows_the_society_rules() {
    let s = parse(TOY).unwrap();
    let runs = expand(&s);
    let trains: Vec<_> = runs.iter().filter(|r| r.kind() == "train").collect();
    // EFT once per seed (not per n); the baseline once per n and seed, in that society.
    assert_eq!(trains.len(), 2 + 2 * 2);
    assert!(trains.iter().any(|r| r.id == "line.train.eft.s0"));
    assert!(trains.iter().any(|r| r.id == "line.train.td3.n2.s1"));
    let evals: Vec<_> = runs.iter().filter(|r| r.kind() == "eval").collect();
    // Per seed and n: proposed at 2 noise levels, fce, without, oracle, td3.
    assert_eq!(evals.len(), 2 * 2 * 6);
    for r in &evals {
        if let Job::Eval {
            method,
            noise,
            groups,
            ..
        } = &r.job
        {
            if method != "proposed" {
                assert_eq!(*noise, 0.0, "noise only varies for proposed: {}", r.id);
            }
            let dep = if method == "td3" {
                format!("line.train.td3.n{groups}.s{}", r.seed)
            } else {
                format!("line.train.eft.s{}", r.seed)
            };
            assert_eq!(r.deps, vec![dep], "{}", r.id);
        }
    }
    assert_eq!(runs.iter().filter(|r| r.kind() == "infer").count(), 2);
    // Stable: the same file gives the same ids and fingerprints; unique ids.
    let again = expand(&parse(TOY).unwrap());
    assert_eq!(runs, again);
    let ids: std::collections::BTreeSet<_> = runs.iter().map(|r| &r.id).collect();
    assert_eq!(ids.len(), runs.len());
    // Shards partition the runs by (experiment, seed) family.
    let a = shard(&runs, 0, 2);
    let b = shard(&runs, 1, 2);
    assert_eq!(a.len() + b.len(), runs.len());
    assert!(a.iter().all(|r| r.seed == 0) && b.iter().all(|r| r.seed == 1));
    assert!(eftb::suite::shard::parse_shard("2/2").is_err());
}

#[test]
fn same_results_for_any_jobs_resume_and_changed_suites() {
    let s = parse(TOY).unwrap();
    let one = fresh("j1");
    let two = fresh("j2");
    let o1 = run_suite(&s, &one, &opts(1)).unwrap();
    assert_eq!(
        (o1.done, o1.failed, o1.ran),
        (expand(&s).len(), 0, expand(&s).len())
    );
    let o2 = run_suite(&s, &two, &opts(3)).unwrap();
    assert_eq!(o2.done, o1.done);
    let (f1, f2) = (result_files(&one), result_files(&two));
    assert!(f1.len() > 40);
    assert_eq!(f1, f2, "the same files whatever the number of workers");

    // Run again: nothing runs, nothing changes.
    let before = std::fs::read(one.join("runs/line.train.eft.s0/done.json")).unwrap();
    let again = run_suite(&s, &one, &opts(2)).unwrap();
    assert_eq!((again.ran, again.skipped), (0, o1.done));
    assert_eq!(
        std::fs::read(one.join("runs/line.train.eft.s0/done.json")).unwrap(),
        before
    );

    // A changed suite under the started folder is refused, naming the runs.
    let changed = parse(&TOY.replace("iterations = 5\nnoise", "iterations = 6\nnoise")).unwrap();
    let e = format!("{:#}", run_suite(&changed, &one, &opts(2)).unwrap_err());
    assert!(
        e.contains("line.eval.proposed.n1.x0.s0 (changed)") && e.contains("--force"),
        "{e}"
    );
    assert!(
        !e.contains("line.eval.fce"),
        "only the runs that differ: {e}"
    );
    // With --force only the changed runs run again; the old ones are kept aside.
    let forced = run_suite(
        &changed,
        &one,
        &Options {
            force: true,
            ..opts(2)
        },
    )
    .unwrap();
    assert_eq!(forced.ran, 8, "2 seeds x 2 n x 2 noise levels of proposed");
    assert!(one.join("stale").read_dir().unwrap().count() == 8);

    // The report: every cell of table.csv is the mean of its rows in scores.csv.
    let rep = eftb::report::build_with(&two, &two.join("report"), true).unwrap();
    let html = std::fs::read_to_string(rep.join("report.html")).unwrap();
    assert!(html.matches("<svg").count() >= 5, "{html}");
    let scores = read_rows(&rep.join("scores.csv"));
    let table = read_rows(&rep.join("table.csv"));
    assert_eq!(table.len(), 5 * 2, "5 methods x 2 n");
    for row in &table {
        let xs: Vec<f64> = scores
            .iter()
            .filter(|s| {
                s["method"] == row["method"]
                    && s["n"] == row["n"]
                    && (s["method"] != "proposed" || s["noise"] == "0")
            })
            .map(|s| s["focal_return"].parse().unwrap())
            .collect();
        let mean: f64 = row["mean"].parse().unwrap();
        assert_eq!(xs.len(), 2);
        assert!((mean - eftb::stats::mean(&xs)).abs() < 1e-9, "{row:?}");
    }
    // paired.csv: two training seeds, so the seed is the unit; every new column recomputed
    // from scores.csv (a seed's mean difference is its focal return minus the reference's).
    let paired = read_rows(&rep.join("paired.csv"));
    assert_eq!(
        paired.len(),
        3 * 2,
        "proposed, fce, oracle against without, 2 n"
    );
    let focal = |m: &str, n: &str, seed: &str| -> f64 {
        scores
            .iter()
            .find(|s| {
                s["method"] == m
                    && s["n"] == n
                    && s["seed"] == seed
                    && (m != "proposed" || s["noise"] == "0")
            })
            .unwrap()["focal_return"]
            .parse()
            .unwrap()
    };
    for row in &paired {
        let (m, n) = (row["method"].as_str(), row["n"].as_str());
        let d: Vec<f64> = ["0", "1"]
            .iter()
            .map(|s| focal(m, n, s) - focal("without", n, s))
            .collect();
        let num = |k: &str| -> f64 { row[k].parse().unwrap() };
        assert_eq!(row["unit"], "training_seed", "{row:?}");
        assert_eq!((row["units"].as_str(), row["pairs"].as_str()), ("2", "4"));
        assert!(
            (num("mean_diff") - eftb::stats::mean(&d)).abs() < 1e-9,
            "{row:?}"
        );
        assert!((num("median_diff") - eftb::stats::median(&d)).abs() < 1e-9);
        assert_eq!(
            row["seed_mean_diffs"].split(';').count(),
            2,
            "{}",
            row["seed_mean_diffs"]
        );
        match eftb::stats::wilcoxon_signed_rank(&d) {
            Some(w) => {
                assert!((num("wilcoxon_p") - w.p).abs() < 1e-9, "{row:?}");
                assert_eq!(row["wilcoxon_method"], w.method.name());
            }
            None => assert!(row["wilcoxon_p"].is_empty(), "{row:?}"),
        }
        if let Some(t) = eftb::stats::paired_t_test(&d, &[0.0, 0.0]) {
            assert!((num("p") - t.p).abs() < 1e-9, "{row:?}");
            assert_eq!(row["df"], "1");
        }
    }
    // infer_reach.csv: the paper's criterion by default, ours beside it; noise.csv: the chance
    // baselines beside the accuracy.
    let reach = read_rows(&rep.join("infer_reach.csv"));
    assert!(!reach.is_empty());
    for r in &reach {
        assert_eq!(r["threshold_l1"], "0.0005", "{r:?}");
        assert_eq!(r["ours_threshold_l1"], "0.05", "{r:?}");
        let (a, b): (usize, usize) = (
            r["reached"].parse().unwrap(),
            r["ours_reached"].parse().unwrap(),
        );
        assert!(a <= b, "{r:?}");
    }
    let noise = read_rows(&rep.join("noise.csv"));
    assert!(noise.iter().any(|r| !r["accuracy_mean"].is_empty()));
    for r in noise.iter().filter(|r| !r["accuracy_mean"].is_empty()) {
        assert!(
            r.contains_key("chance_centre_accuracy") && r.contains_key("chance_uniform_accuracy")
        );
    }
    let agg = read_rows(&rep.join("aggregate.csv"));
    assert_eq!(agg.len(), 5);
    assert!(agg
        .iter()
        .filter(|a| a["method"] != "without")
        .all(|a| !a["p_improvement"].is_empty()));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("marl_eval.json")).unwrap())
            .unwrap();
    let run = &json["toy"]["line_n2"]["proposed"]["run_1"];
    assert_eq!(run["step_0"]["return"].as_array().unwrap().len(), 2);
    assert_eq!(run["absolute_metrics"]["return"], run["step_0"]["return"]);
}

/// A changed training key reruns every run made from that training run (issue 24): with
/// `--force` the folder ends byte for byte as a fresh folder of the changed suite; `done.json`
/// records the inputs' fingerprints; the report refuses a folder where a result was made from
/// another checkpoint than the one it holds, and says which runs it could not check.
#[test]
fn a_changed_training_run_reruns_everything_made_from_it() {
    let s = parse(TOY).unwrap();
    let dir = fresh("upstream");
    run_suite(&s, &dir, &opts(2)).unwrap();
    let changed = parse(&TOY.replace("episodes = 4", "episodes = 6")).unwrap();
    let e = format!("{:#}", run_suite(&changed, &dir, &opts(2)).unwrap_err());
    for id in [
        "line.train.eft.s0 (changed)",
        "line.train.td3.n1.s1 (changed)",
        "line.eval.fce.n1.s0 (input changed)",
        "32 runs differ",
    ] {
        assert!(e.contains(id), "{id} in {e}");
    }
    let forced = run_suite(
        &changed,
        &dir,
        &Options {
            force: true,
            ..opts(2)
        },
    )
    .unwrap();
    assert_eq!(
        (forced.ran, forced.skipped),
        (expand(&changed).len(), 0),
        "every run depends on a training run"
    );
    let clean = fresh("upstream-clean");
    run_suite(&changed, &clean, &opts(1)).unwrap();
    assert_eq!(result_files(&dir), result_files(&clean));

    // done.json names the inputs with their fingerprints, as the inputs' records have them.
    let done = |d: &Path, id: &str| -> serde_json::Value {
        serde_json::from_str(
            &std::fs::read_to_string(d.join("runs").join(id).join("done.json")).unwrap(),
        )
        .unwrap()
    };
    let ev = done(&dir, "line.eval.fce.n1.s0");
    assert_eq!(
        ev["inputs"]["line.train.eft.s0"],
        done(&dir, "line.train.eft.s0")["fingerprint"]
    );
    assert!(done(&dir, "line.train.eft.s0").get("inputs").is_none());

    // An evaluation of the old checkpoint put back beside the new one: the report refuses it.
    let stale = dir.join("stale");
    let old = std::fs::read_dir(&stale)
        .unwrap()
        .flatten()
        .find(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with("line.eval.fce.n1.s0-")
        })
        .unwrap()
        .path();
    let here = dir.join("runs/line.eval.fce.n1.s0");
    std::fs::remove_dir_all(&here).unwrap();
    std::fs::rename(&old, &here).unwrap();
    let e = format!("{:#}", eftb::report::load(&dir).unwrap_err());
    assert!(
        e.contains("line.eval.fce.n1.s0 (made from line.train.eft.s0 at")
            && e.contains("eftb suite run"),
        "{e}"
    );
    // ... and the next run redoes it, byte for byte.
    let again = run_suite(&changed, &dir, &opts(2)).unwrap();
    assert_eq!(again.ran, 1);
    assert_eq!(result_files(&dir), result_files(&clean));

    // A record from before inputs were kept: read, and said; the next run redoes it.
    let p = clean.join("runs/line.eval.fce.n1.s0/done.json");
    let mut v = done(&clean, "line.eval.fce.n1.s0");
    let own = expand(&changed)
        .into_iter()
        .find(|r| r.id == "line.eval.fce.n1.s0")
        .unwrap()
        .fingerprint();
    v.as_object_mut().unwrap().remove("inputs");
    v["fingerprint"] = serde_json::Value::String(own);
    std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
    let data = eftb::report::load(&clean).unwrap();
    assert_eq!((data.done, data.legacy), (expand(&changed).len(), 1));
    let rep = eftb::report::build_with(&clean, &clean.join("report"), true).unwrap();
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(
        md.contains("1 finished run(s) were recorded before"),
        "{md}"
    );
    assert_eq!(run_suite(&changed, &clean, &opts(1)).unwrap().ran, 1);
    assert_eq!(eftb::report::load(&clean).unwrap().legacy, 0);
}

fn read_rows(p: &Path) -> Vec<BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(p).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    r.records()
        .map(|rec| {
            h.iter()
                .cloned()
                .zip(rec.unwrap().iter().map(str::to_string))
                .collect()
        })
        .collect()
}

#[test]
fn a_failed_run_is_recorded_and_retried() {
    let s = parse(TOY).unwrap();
    let dir = fresh("fail");
    let failing = |run: &eftb::suite::Run, stage: &Path, runs: &Path| {
        if run.id == "line.train.td3.n1.s1" {
            anyhow::bail!("NaN critic loss (injected)");
        }
        if run.id == "line.eval.fce.n1.s0" {
            panic!("injected panic");
        }
        eftb::suite::job::execute(run, stage, runs)
    };
    let o = run_suite_with(&s, &dir, &opts(2), &failing).unwrap();
    assert_eq!(o.failed, 2);
    assert_eq!(
        o.blocked, 1,
        "the td3 evaluation at n = 1, seed 1 waits on the failed training"
    );
    assert_eq!(o.done, expand(&s).len() - 3);
    let err = std::fs::read_to_string(dir.join("runs/line.train.td3.n1.s1/error.json")).unwrap();
    assert!(err.contains("NaN critic loss"));
    let manifest = std::fs::read_to_string(dir.join("manifest.csv")).unwrap();
    assert!(
        manifest.contains("line.eval.fce.n1.s0,eval,line,0,failed")
            && manifest.contains("injected panic"),
        "{manifest}"
    );
    assert!(
        manifest.contains("blocked")
            && manifest.contains("dependency failed: line.train.td3.n1.s1")
    );
    // Run again with the real jobs: only the three run.
    let again = run_suite(&s, &dir, &opts(2)).unwrap();
    assert_eq!((again.ran, again.failed, again.blocked), (3, 0, 0));
    assert!(!dir.join("runs/line.train.td3.n1.s1/error.json").exists());
}

#[test]
fn shards_merged_equal_the_whole_suite() {
    let s = parse(TOY).unwrap();
    let whole = fresh("whole");
    run_suite(&s, &whole, &opts(2)).unwrap();
    let (a, b) = (fresh("shard0"), fresh("shard1"));
    run_suite(
        &s,
        &a,
        &Options {
            shard: Some((0, 2)),
            ..opts(2)
        },
    )
    .unwrap();
    run_suite(
        &s,
        &b,
        &Options {
            shard: Some((1, 2)),
            ..opts(2)
        },
    )
    .unwrap();
    assert!(result_files(&a).len() < result_files(&whole).len());
    let merged = fresh("merged");
    let entries = eftb::suite::merge::merge(&[a.as_path(), b.as_path()], &merged).unwrap();
    assert!(entries.iter().all(|e| e.state == State::Done));
    assert_eq!(result_files(&merged), result_files(&whole));
    // Merging again is a no-op; a different suite's folder is refused.
    eftb::suite::merge::merge(&[a.as_path(), b.as_path()], &merged).unwrap();
    let other = fresh("other");
    let s2 = parse(&TOY.replace("seeds = [0, 1]", "seeds = [0, 1, 2]")).unwrap();
    run_suite(
        &s2,
        &other,
        &Options {
            dry_run: true,
            ..opts(1)
        },
    )
    .unwrap();
    run_suite(
        &s2,
        &other,
        &Options {
            shard: Some((2, 3)),
            ..opts(1)
        },
    )
    .unwrap();
    let e = eftb::suite::merge::merge(&[a.as_path(), other.as_path()], &fresh("m2")).unwrap_err();
    assert!(format!("{e:#}").contains("different suite"), "{e:#}");
}

/// Kill a real `eftb suite run` with SIGKILL once some runs have finished, check that no
/// partial run counts as finished, resume, and compare with an uninterrupted run.
#[test]
fn kill_9_mid_suite_then_resume() {
    let file = common::tmp("suite", "kill.toml");
    std::fs::write(&file, TOY.replace("episodes = 4", "episodes = 150")).unwrap();
    let dir = fresh("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_eftb"))
        .args([
            "suite",
            "run",
            file.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--jobs",
            "2",
            "--no-report",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let finished = |d: &Path| -> Vec<String> {
        std::fs::read_dir(d.join("runs"))
            .map(|rd| {
                rd.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| !n.starts_with('.'))
                    .collect()
            })
            .unwrap_or_default()
    };
    let total = expand(&Suite::load(&file).unwrap()).len();
    for _ in 0..6000 {
        if finished(&dir).len() >= 3 || child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let at_kill = finished(&dir);
    assert!(
        at_kill.len() >= 3 && at_kill.len() < total,
        "killed mid-suite: {} of {total}",
        at_kill.len()
    );
    // Every run folder that exists is complete and marked done; partial work is only in
    // staging folders, which never count.
    let s = Suite::load(&file).unwrap();
    let runs = expand(&s);
    let fps = eftb::suite::plan::fingerprints(&runs);
    for id in &at_kill {
        let run = runs.iter().find(|r| &r.id == id).unwrap();
        let (state, _, _) = eftb::suite::runner::state_on_disk(&dir, run, &fps);
        assert_eq!(state, State::Done, "{id}");
    }
    let kept: BTreeMap<String, Vec<u8>> = at_kill
        .iter()
        .map(|id| {
            (
                id.clone(),
                std::fs::read(dir.join("runs").join(id).join("done.json")).unwrap(),
            )
        })
        .collect();
    // Resume with the command line.
    let (ok, out, err) = common::eftb(&[
        "suite",
        "run",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    assert!(ok, "{out}{err}");
    assert!(
        out.contains(&format!("{} already finished", at_kill.len())),
        "{out}"
    );
    assert!(out.contains("report.html"), "{out}");
    for (id, d) in &kept {
        assert_eq!(
            &std::fs::read(dir.join("runs").join(id).join("done.json")).unwrap(),
            d,
            "{id} was redone"
        );
    }
    let clean = fresh("unkilled");
    run_suite(&s, &clean, &opts(2)).unwrap();
    assert_eq!(result_files(&dir), result_files(&clean));
}

/// `without:<learner>`: the paper's "without EFT" comparison, another learner's policy as the
/// focal agent among the EFT-policy society. It depends on both training runs, runs, and its
/// focal agent is not the EFT policy's (the returns differ from `without`'s, same societies).
#[test]
fn without_another_learner_as_the_focal_agent() {
    let text = TOY
        .replace(
            r#"methods = ["proposed", "fce", "without", "oracle"]"#,
            r#"methods = ["without", "without:td3"]"#,
        )
        .replace("seeds = [0, 1]", "seeds = [0]")
        .replace("groups = [1, 2]", "groups = [2]");
    let s = parse(&text).unwrap();
    let runs = expand(&s);
    let w = runs
        .iter()
        .find(|r| r.id == "line.eval.without-td3.n2.s0")
        .expect("a without-td3 run");
    assert_eq!(
        w.deps,
        vec![
            "line.train.eft.s0".to_string(),
            "line.train.td3.n2.s0".to_string()
        ]
    );
    // Refused: an unlisted learner, the EFT learner itself, an unknown method.
    for (m, want) in [
        ("without:maddpg", "another of `learners` (td3)"),
        ("without:eft", "another of `learners`"),
        ("sideways", "or without:<learner>"),
    ] {
        let bad = text.replace("\"without:td3\"", &format!("\"{m}\""));
        let e = parse(&bad).unwrap_err();
        assert!(e.contains("methods") && e.contains(want), "{m}: {e}");
    }
    let out = fresh("without-td3");
    let summary = run_suite(&s, &out, &opts(2)).unwrap();
    assert_eq!(summary.failed, 0, "{summary:?}");
    let read =
        |id: &str| std::fs::read_to_string(out.join("runs").join(id).join("eval.csv")).unwrap();
    let (a, b) = (
        read("line.eval.without.n2.s0"),
        read("line.eval.without-td3.n2.s0"),
    );
    assert_eq!(a.lines().count(), b.lines().count());
    assert_ne!(a, b, "the focal agent's policy must change the episode");
    let report = eftb::report::build(&out, &out.join("report")).unwrap();
    let scores = std::fs::read_to_string(report.join("scores.csv")).unwrap();
    assert!(scores.contains("without:td3"), "{scores}");
    // One training seed: the unit is the society; recomputed from the eval.csv rows of agent 0.
    let focal = |id: &str| -> Vec<f64> {
        let rows = read_rows(&out.join("runs").join(id).join("eval.csv"));
        let mut by: BTreeMap<u64, f64> = BTreeMap::new();
        for r in rows.iter().filter(|r| r["agent"] == "0") {
            by.insert(r["seed"].parse().unwrap(), r["return"].parse().unwrap());
        }
        by.into_values().collect()
    };
    let (x, r) = (
        focal("line.eval.without-td3.n2.s0"),
        focal("line.eval.without.n2.s0"),
    );
    let d: Vec<f64> = x.iter().zip(&r).map(|(a, b)| a - b).collect();
    let paired = read_rows(&report.join("paired.csv"));
    assert_eq!(paired.len(), 1, "{paired:?}");
    let row = &paired[0];
    assert_eq!(row["unit"], "society");
    assert_eq!(row["units"], d.len().to_string());
    assert_eq!(row["pairs"], d.len().to_string());
    let num = |k: &str| -> f64 { row[k].parse().unwrap() };
    assert!(
        (num("mean_diff") - eftb::stats::mean(&d)).abs() < 1e-9,
        "{row:?}"
    );
    assert!((num("median_diff") - eftb::stats::median(&d)).abs() < 1e-9);
    if let Some(w) = eftb::stats::wilcoxon_signed_rank(&d) {
        assert!((num("wilcoxon_p") - w.p).abs() < 1e-9, "{row:?}");
    }
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("within-seed evidence only"), "{md}");
}

/// Training runs of a suite that sets `train.checkpoint_every` resume from their last training
/// state: after a `kill -9` in the middle of training (the state in `runs/.partial-<id>/`), and
/// from a run trained by hand with `eftb train --checkpoint-every` and copied there. Either way
/// the results equal an uninterrupted suite's, `done.json` says where the run resumed, and no
/// training state is left in the finished folders.
#[test]
fn training_runs_resume_from_their_last_checkpoint() {
    let text = |episodes: u64| {
        format!(
            r#"
name = "ckpt"

[[experiment]]
name = "line"
env = "toy/line"
seeds = [0]
learners = ["eft"]

[experiment.train]
episodes = {episodes}
steps = 10
checkpoint_every = 2

[experiment.train.config.eft]
learning_starts = 20
random_transitions = 20
batch_size = 16
hidden = [8]
"#
        )
    };
    let file = common::tmp("suite", "ckpt.toml");
    std::fs::write(&file, text(400)).unwrap();
    let s = Suite::load(&file).unwrap();
    let runs = expand(&s);
    assert_eq!(runs.len(), 1);
    let run = &runs[0];
    // checkpoint_every is no part of the fingerprint: the same run as without it.
    let plain = Suite::parse(&file, &text(400).replace("checkpoint_every = 2\n", "")).unwrap();
    assert_eq!(expand(&plain)[0].fingerprint(), run.fingerprint());
    assert_eq!(run.checkpoint_every(), Some(2));
    let e = parse(&text(4).replace("checkpoint_every = 2", "checkpoint_every = 0")).unwrap_err();
    assert!(
        e.contains("train.checkpoint_every") && e.contains("at least 1"),
        "{e}"
    );
    // train.eval_every is part of the fingerprint (the run's outputs gain train_eval.csv);
    // 0, and eval_episodes without it, are refused by name.
    let with_eval = text(400).replace(
        "checkpoint_every = 2",
        "checkpoint_every = 2\neval_every = 5",
    );
    let evaluated = Suite::parse(&file, &with_eval).unwrap();
    assert_ne!(expand(&evaluated)[0].fingerprint(), run.fingerprint());
    let e = parse(&with_eval.replace("eval_every = 5", "eval_every = 0")).unwrap_err();
    assert!(
        e.contains("train.eval_every") && e.contains("at least 1"),
        "{e}"
    );
    let e = parse(&text(4).replace("checkpoint_every = 2", "eval_episodes = 3")).unwrap_err();
    assert!(
        e.contains("train.eval_episodes") && e.contains("train.eval_every"),
        "{e}"
    );

    let final_files = |dir: &Path| -> BTreeMap<String, Vec<u8>> {
        let d = dir.join("runs").join(&run.id);
        assert!(
            !d.join("train_state.bin").exists(),
            "state left in {}",
            d.display()
        );
        assert!(!eftb::suite::runner::partial_dir(dir, run).exists());
        ["train.csv", "checkpoint.json"]
            .iter()
            .map(|f| (f.to_string(), std::fs::read(d.join(f)).unwrap()))
            .collect()
    };
    let resumed_at = |dir: &Path| -> Option<u64> {
        let t = std::fs::read_to_string(dir.join("runs").join(&run.id).join("done.json")).unwrap();
        let done: eftb::suite::runner::Done = serde_json::from_str(&t).unwrap();
        done.resumed_at
    };
    let clean = fresh("ckpt-clean");
    run_suite(&s, &clean, &opts(1)).unwrap();
    assert_eq!(resumed_at(&clean), None);
    let want = final_files(&clean);

    // kill -9 once a training state exists, then run the suite again.
    let dir = fresh("ckpt-killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_eftb"))
        .args([
            "suite",
            "run",
            file.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .args(["--no-report"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let state = eftb::suite::runner::partial_dir(&dir, run).join("train_state.bin");
    for _ in 0..6000 {
        if state.is_file() || child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(state.is_file(), "killed before the first checkpoint");
    run_suite(&s, &dir, &opts(1)).unwrap();
    let at = resumed_at(&dir).expect("resumed");
    assert!(
        (2..400).contains(&at) && at % 2 == 0,
        "resumed at episode {at}"
    );
    assert_eq!(final_files(&dir), want);

    // A run trained by hand, copied in as the partial run.
    let by_hand = fresh("ckpt-by-hand");
    let (ok, out, err) = common::eftb(&[
        "train",
        "--env",
        "toy/line",
        "--algo",
        "eft",
        "--seed",
        "0",
        "--episodes",
        "6",
        "--steps",
        "10",
        "--checkpoint-every",
        "2",
        "--config",
        r#"{"learning_starts": 20, "random_transitions": 20, "batch_size": 16, "hidden": [8]}"#,
        "--out",
        by_hand.to_str().unwrap(),
    ]);
    assert!(ok, "{out}{err}");
    let adopted = fresh("ckpt-adopted");
    let partial = eftb::suite::runner::partial_dir(&adopted, run);
    std::fs::create_dir_all(&partial).unwrap();
    for f in ["train_state.bin", "train.csv", "checkpoint.json"] {
        std::fs::copy(by_hand.join(f), partial.join(f)).unwrap();
    }
    run_suite(&s, &adopted, &opts(1)).unwrap();
    assert_eq!(resumed_at(&adopted), Some(6));
    assert_eq!(final_files(&adopted), want);

    // A partial run of another configuration (its run.json's fingerprint differs) is
    // discarded, not resumed.
    let stale = fresh("ckpt-stale");
    let partial = eftb::suite::runner::partial_dir(&stale, run);
    std::fs::create_dir_all(&partial).unwrap();
    for f in ["train_state.bin", "train.csv", "checkpoint.json"] {
        std::fs::copy(by_hand.join(f), partial.join(f)).unwrap();
    }
    std::fs::write(
        partial.join("run.json"),
        serde_json::json!({"run": run, "fingerprint": "0000000000000000", "commit": "x", "outputs": []})
            .to_string(),
    )
    .unwrap();
    run_suite(&s, &stale, &opts(1)).unwrap();
    assert_eq!(resumed_at(&stale), None);
    assert_eq!(final_files(&stale), want);
}

/// `train.baselines = "space"`: the baselines train once per seed on the character space (as
/// the EFT policy does) and are evaluated in every society; a bad value is named.
#[test]
fn baselines_trained_on_the_space() {
    let text = TOY
        .replace("seeds = [0, 1]", "seeds = [0]")
        .replace(
            r#"methods = ["proposed", "fce", "without", "oracle"]"#,
            r#"methods = ["without", "without:td3"]"#,
        )
        .replace(
            "episodes = 4\n",
            "episodes = 4\nbaselines = \"space\"\nspace = { kind = \"box\", low = [0.2, 0.0], high = [1.0, 2.0] }\n",
        );
    let e = parse(&text.replace("\"space\"\nspace", "\"spaces\"\nspace")).unwrap_err();
    assert!(
        e.contains("train.baselines") && e.contains("`spaces`: allowed society, space"),
        "{e}"
    );
    let s = parse(&text).unwrap();
    let runs = expand(&s);
    let trains: Vec<&str> = runs
        .iter()
        .filter(|r| r.kind() == "train")
        .map(|r| r.id.as_str())
        .collect();
    assert_eq!(trains, ["line.train.eft.s0", "line.train.td3.s0"]);
    for r in runs.iter().filter(|r| r.kind() == "eval") {
        let Job::Eval {
            method,
            groups,
            society,
            ..
        } = &r.job
        else {
            unreachable!()
        };
        let want_society = (method == "td3").then_some(*groups);
        assert_eq!(*society, want_society, "{}", r.id);
        if method.contains("td3") {
            assert!(
                r.deps.contains(&"line.train.td3.s0".to_string()),
                "{}",
                r.id
            );
        }
    }
    let dir = fresh("baselines-space");
    let o = run_suite(&s, &dir, &opts(2)).unwrap();
    assert_eq!(o.failed, 0);
    // The td3 policy's own evaluation ran in each society n (the groups column of eval.csv).
    for n in [1, 2] {
        let rows = read_rows(&dir.join(format!("runs/line.eval.td3.n{n}.s0/eval.csv")));
        let groups: std::collections::BTreeSet<&str> =
            rows.iter().map(|r| r["group"].as_str()).collect();
        assert_eq!(groups.len(), n, "n = {n}: groups {groups:?}");
    }
}

/// `infer.space`: inference searches another space than the one the policy trained on (the
/// out-of-distribution study); without it the estimate is projected onto the training space.
#[test]
fn inference_searches_the_given_space() {
    let narrow = TOY
        .replace("seeds = [0, 1]", "seeds = [0]")
        .replace("groups = [1, 2]", "groups = []")
        .replace(
            r#"methods = ["proposed", "fce", "without", "oracle"]"#,
            "methods = []",
        )
        .replace(r#"learners = ["eft", "td3"]"#, r#"learners = ["eft"]"#)
        .replace(
            "[experiment.train.config.td3]",
            "[experiment.train.config.unused]",
        )
        .replace(
            "episodes = 4\n",
            "episodes = 4\nspace = { kind = \"box\", low = [0.2, 0.0], high = [0.4, 2.0] }\n",
        )
        .replace("characters = [[0.5, 0.2]]", "characters = [[0.9, 0.2]]")
        .replace("iterations = 5\n\"#", "iterations = 200\n\"#");
    let cut = |t: &str, from: &str, to: &str| {
        t[..t.find(from).unwrap()].to_string() + &t[t.find(to).unwrap()..]
    };
    let narrow = cut(
        &narrow,
        "[experiment.train.config.unused]",
        "[experiment.eval]",
    );
    let narrow = cut(&narrow, "[experiment.eval]", "[experiment.infer]");
    let wide =
        format!("{narrow}space = {{ kind = \"box\", low = [0.0, 0.0], high = [1.0, 2.0] }}\n");
    let bad = format!("{narrow}space = {{ kind = \"box\", low = [0.0], high = [1.0] }}\n");
    let e = parse(&bad).unwrap_err();
    assert!(e.contains("`infer.space`"), "{e}");
    let last_c1 = |text: &str, tag: &str| -> Vec<f64> {
        let s = parse(text).unwrap();
        let dir = fresh(tag);
        assert_eq!(run_suite(&s, &dir, &opts(1)).unwrap().failed, 0);
        read_rows(&dir.join("runs/line.infer.c0.t10.x0.s0/infer.csv"))
            .iter()
            .map(|r| r["c_1"].parse().unwrap())
            .collect()
    };
    let projected = last_c1(&narrow, "infer-narrow");
    assert!(
        projected.iter().all(|c| (0.2..=0.4).contains(c)),
        "{projected:?}"
    );
    let searched = last_c1(&wide, "infer-wide");
    assert!(
        searched.iter().all(|c| (0.0..=1.0).contains(c)),
        "{searched:?}"
    );
    // The same trajectory searched in a wider space: the estimate leaves the training space.
    assert!(
        searched.iter().any(|c| !(0.2..=0.4).contains(c)),
        "{searched:?}"
    );
}

/// `infer.likelihood`: `eiv` reaches every inference run of the experiment; an unknown name is
/// refused with the allowed ones; leaving it out (or `default`) plans the runs as before.
#[test]
fn inference_likelihood_key() {
    let with = |v: &str| {
        TOY.replace(
            "[experiment.infer]\n",
            &format!("[experiment.infer]\nlikelihood = \"{v}\"\nnoise = [0.0, 0.1]\n"),
        )
    };
    let likelihoods = |text: &str| -> Vec<Option<String>> {
        expand(&parse(text).unwrap())
            .into_iter()
            .filter_map(|r| match r.job {
                Job::Infer { likelihood, .. } => Some(likelihood),
                _ => None,
            })
            .collect()
    };
    let eiv = likelihoods(&with("eiv"));
    assert!(
        !eiv.is_empty() && eiv.iter().all(|l| l.as_deref() == Some("eiv")),
        "{eiv:?}"
    );
    let plain = likelihoods(&with("default"));
    assert!(plain.iter().all(Option::is_none), "{plain:?}");
    assert!(likelihoods(TOY).iter().all(Option::is_none));
    let e = parse(&with("exact")).unwrap_err();
    assert!(
        e.contains("`infer.likelihood`") && e.contains("allowed default, eiv"),
        "{e}"
    );
}

/// `[experiment.diversity]`: `eftb diversity` on each seed's eft policy, its figures in the
/// report's `diversity.csv` and a section of `report.md`; bad settings refused naming the key.
#[test]
fn diversity_runs_on_each_seeds_policy_and_reaches_the_report() {
    let text = TOY.replace("groups = [1, 2]", "groups = []").replace(
        r#"methods = ["proposed", "fce", "without", "oracle"]"#,
        "methods = []",
    );
    let text = text[..text.find("[experiment.eval]").unwrap()].to_string();
    let with = |block: &str| format!("{text}\n[experiment.diversity]\n{block}");
    let e = parse(&with("characters = \"grid:1\"\n")).unwrap_err();
    assert!(
        e.contains("diversity.characters") && e.contains("N >= 2"),
        "{e}"
    );
    let e = parse(&with("characters = [[0.5, 3.0]]\n")).unwrap_err();
    assert!(
        e.contains("diversity.characters") && e.contains("[0, 1]"),
        "{e}"
    );
    let e = parse(&with("placements = 0\n")).unwrap_err();
    assert!(e.contains("diversity.placements"), "{e}");
    let no_eft =
        with("placements = 2\n").replace(r#"learners = ["eft", "td3"]"#, r#"learners = ["td3"]"#);
    let (a, b) = (
        no_eft.find("[experiment.train.config.eft]").unwrap(),
        no_eft.find("[experiment.train.config.td3]").unwrap(),
    );
    let e = parse(&format!("{}{}", &no_eft[..a], &no_eft[b..])).unwrap_err();
    assert!(e.contains("add it to `learners`"), "{e}");

    let s = parse(&with("placements = 2\nsteps = 10\n")).unwrap();
    let ids: Vec<String> = expand(&s)
        .iter()
        .filter(|r| r.kind() == "diversity")
        .map(|r| format!("{} <- {:?}", r.id, r.deps))
        .collect();
    assert_eq!(
        ids,
        [
            r#"line.diversity.s0 <- ["line.train.eft.s0"]"#,
            r#"line.diversity.s1 <- ["line.train.eft.s1"]"#
        ]
    );
    let dir = fresh("diversity");
    assert_eq!(run_suite(&s, &dir, &opts(2)).unwrap().failed, 0);
    let rep = eftb::report::build(&dir, &dir.join("report")).unwrap();
    let rows = read_rows(&rep.join("diversity.csv"));
    for seed in ["0", "1"] {
        let run = dir.join(format!("runs/line.diversity.s{seed}"));
        // The report's eta^2 are the run's own.
        let eta = read_rows(&run.join("eta2.csv"));
        let mine: Vec<&BTreeMap<String, String>> =
            rows.iter().filter(|r| r["seed"] == seed).collect();
        assert_eq!(mine.len(), eta.len(), "seed {seed}");
        for (r, e) in mine.iter().zip(&eta) {
            assert_eq!(r["quantity"], e["quantity"]);
            let (a, b) = (&r["eta2"], &e["eta2"]);
            assert!(
                a == b || (a.parse::<f64>().unwrap() - b.parse::<f64>().unwrap()).abs() < 1e-9,
                "seed {seed} {}: {a} vs {b}",
                r["quantity"]
            );
            assert_eq!(r["run"], format!("line.diversity.s{seed}"));
        }
        // corners+centre of [0, 1]^2: 5 characters, 2 placements each.
        assert_eq!(read_rows(&run.join("per_character.csv")).len(), 5 * 2);
    }
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md.contains("Character diversity (`eftb diversity`"), "{md}");
    assert!(
        md.contains("| training seed | eta² speed | eta² return | eta² return / ceiling |"),
        "{md}"
    );
    // One row per training seed, a cell for every column.
    for seed in ["0", "1"] {
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| {seed} | ")))
            .unwrap_or_else(|| panic!("no row for seed {seed}: {md}"));
        assert_eq!(row.matches('|').count(), 8, "{row}");
    }
}

/// A diversity run meets the evaluated societies (`eval.params` over `params`), as the eval
/// runs do: a one-vehicle ring-eftm policy studied among 3 learning agents.
#[test]
fn diversity_runs_in_the_evaluated_societies() {
    let text = r#"
name = "eftm"

[[experiment]]
name = "one"
env = "driving/ring-eftm"
params = { agents = 1, horizon = 20, warmup_steps = 5 }
seeds = [0]
learners = ["eft"]
methods = ["fce"]
groups = [2]

[experiment.train]
episodes = 1

[experiment.eval]
seeds = 1
params = { agents = 3, idm_humans = 0 }

[experiment.diversity]
placements = 1
"#;
    let runs = expand(&parse(text).unwrap());
    let params = |kind: &str| -> Vec<(String, String)> {
        runs.iter()
            .find(|r| r.kind() == kind)
            .unwrap()
            .params
            .clone()
    };
    let div = params("diversity");
    let get = |k: &str| {
        div.iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.as_str())
    };
    assert_eq!(get("agents"), Some("3"));
    assert_eq!(get("idm_humans"), Some("0"));
    assert_eq!(get("horizon"), Some("20"));
    assert_ne!(params("train"), div);
}
