//! The statistics against the Python libraries themselves on the same data: scipy (t interval,
//! Welch's test, paired t, Wilcoxon signed-rank test, median, a uniform guess's expected error),
//! statsmodels (Holm), rliable (IQM, mean, probability of improvement, performance profiles,
//! stratified bootstrap intervals) and marl-eval (reading our JSON).
//!
//! Needs the venv of `scripts/setup-python.sh` (which installs `requirements-stats.txt`); it is
//! skipped, saying so, when `.venv/bin/python` is absent. CI creates the venv, so there it runs.

mod common;

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use eftb::report::{Data, Score};
use eftb::stats;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn python() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let venv = std::env::var_os("VIRTUAL_ENV").map_or(root.join(".venv"), PathBuf::from);
    let py = venv.join("bin/python");
    py.is_file().then_some(py)
}

/// The request's answer from `scripts/check_stats.py`.
fn check_stats(py: &std::path::Path, req: &serde_json::Value) -> serde_json::Value {
    let mut child = Command::new(py)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scripts/check_stats.py"
        ))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python starts");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(req.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "check_stats.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The venv's python; without it, fail under the python feature (CI's second pass, after
/// scripts/setup-python.sh), else skip saying so.
fn python_or_skip() -> Option<PathBuf> {
    let py = python();
    if py.is_none() {
        if cfg!(feature = "python") {
            panic!("no .venv/bin/python: run scripts/setup-python.sh (the python feature's tests need it)");
        }
        eprintln!("SKIPPED: no .venv/bin/python (run scripts/setup-python.sh; required with --features python)");
    }
    py
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: ours {a}, reference {b}");
}

fn matrix(rng: &mut ChaCha8Rng, runs: usize, tasks: usize, shift: f64) -> Vec<Vec<f64>> {
    (0..runs)
        .map(|_| {
            (0..tasks)
                .map(|t| shift + t as f64 + rng.gen_range(-2.0..2.0f64))
                .collect()
        })
        .collect()
}

#[test]
fn statistics_match_scipy_rliable_and_marl_eval() {
    let Some(py) = python_or_skip() else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    // 11 and 13 samples: degrees of freedom where the old hand-typed table was wrong.
    let a: Vec<f64> = (0..11).map(|_| rng.gen_range(0.0..10.0)).collect();
    let b: Vec<f64> = (0..13).map(|_| rng.gen_range(2.0..14.0)).collect();
    let p = vec![0.01, 0.04, 0.03, 0.2, 0.001];
    let x = matrix(&mut rng, 7, 3, 0.5);
    let y = matrix(&mut rng, 7, 3, 0.0);
    let taus: Vec<f64> = (0..20).map(|i| -2.0 + i as f64 * 0.3).collect();
    let reps = 5_000;
    // Wilcoxon signed-rank vectors, n = 5..30: continuous (exact distribution), rounded to one
    // decimal (ties), and with zeros; scipy's `auto` switches between exact, sign flips
    // (n <= 13 with ties or zeros) and the normal approximation on exactly these.
    let mut wil: Vec<Vec<f64>> = Vec::new();
    for n in [5usize, 6, 8, 10, 12, 13, 14, 17, 20, 25, 30] {
        let cont: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..2.0)).collect();
        let tied: Vec<f64> = cont.iter().map(|x| (x * 10.0f64).round() / 10.0).collect();
        let mut zeros = tied.clone();
        zeros[0] = 0.0;
        zeros[n / 2] = 0.0;
        wil.extend([cont, tied, zeros]);
    }
    // Big ties: every |d| one of three values.
    wil.push(vec![
        1.0, -1.0, 2.0, 2.0, -3.0, 1.0, 3.0, 2.0, -2.0, 1.0, 3.0,
    ]);
    wil.push((0..20).map(|i| [1.0, -2.0, 2.0, 3.0][i % 4]).collect());
    // The full-budget driving pattern: small differences and one society far out.
    wil.push(vec![
        -0.4, 0.2, -1.1, 0.3, -0.5, 119.0, -0.2, 0.1, -0.9, 0.6,
    ]);
    // Chance baselines: a uniform guess's expected error in the authors' box, for true values
    // inside it, on its edges and outside it.
    let uniform_abs: Vec<[f64; 3]> = vec![
        [1.5, 2.0, 1.56],
        [1.5, 2.0, 2.0],
        [0.1, 0.5, 0.141],
        [0.1, 0.5, 0.1],
        [0.2, 0.8, 0.0],
        [0.2, 0.8, 0.95],
        [0.0, 1.0, 0.5],
    ];
    // marl-eval: three methods, two tasks (n levels), three seeds.
    let mut data = Data::default();
    for m in ["proposed", "fce", "without"] {
        for n in [1u64, 2] {
            for seed in 0..3u64 {
                let per_seed: Vec<f64> = (0..4).map(|_| rng.gen_range(-5.0..5.0)).collect();
                data.scores.push(Score {
                    experiment: "ring".into(),
                    env: "driving/ring".into(),
                    method: m.into(),
                    n,
                    noise: 0.0,
                    seed,
                    focal: stats::mean(&per_seed),
                    all: 0.0,
                    per_seed,
                    run: format!("r{m}{n}{seed}"),
                    frames: 1000,
                });
            }
        }
    }
    data.runs = Vec::new();
    let marl = eftb::report::marl_eval::to_json_experiments(&data, &["ring".to_string()]);
    let req = serde_json::json!({
        "a": a, "b": b, "p": p, "x": x, "y": y, "taus": taus, "reps": reps,
        "marl_eval": marl, "marl_eval_env": "driving", "wilcoxon": wil, "uniform_abs": uniform_abs,
    });
    let r = check_stats(&py, &req);
    let g = |v: &serde_json::Value| v.as_f64().unwrap();

    let s = stats::ci95(&a);
    close(s.low(), g(&r["t_interval"][0]), 1e-9, "t interval low");
    close(s.high(), g(&r["t_interval"][1]), 1e-9, "t interval high");
    let w = stats::welch_t_test(&a, &b).unwrap();
    close(w.t, g(&r["welch"]["t"]), 1e-9, "Welch t");
    close(w.df, g(&r["welch"]["df"]), 1e-9, "Welch df");
    close(w.p, g(&r["welch"]["p"]), 1e-9, "Welch p");
    let pt = stats::paired_t_test(&a, &b[..a.len()]).unwrap();
    close(pt.t, g(&r["paired"]["t"]), 1e-9, "paired t");
    close(pt.p, g(&r["paired"]["p"]), 1e-9, "paired p");
    let refs = r["wilcoxon"].as_array().unwrap();
    assert_eq!(refs.len(), wil.len());
    let mut methods = std::collections::BTreeSet::new();
    for (d, h) in wil.iter().zip(refs) {
        let w = stats::wilcoxon_signed_rank(d).unwrap();
        methods.insert(w.method.name());
        close(
            w.statistic,
            g(&h[0]),
            1e-9,
            &format!("Wilcoxon statistic {d:?}"),
        );
        close(
            w.p,
            g(&h[1]),
            1e-9,
            &format!("Wilcoxon p ({:?}) {d:?}", w.method),
        );
        close(stats::median(d), g(&h[2]), 1e-12, &format!("median {d:?}"));
    }
    assert_eq!(
        methods.len(),
        3,
        "every p-value method checked: {methods:?}"
    );
    let refs = r["uniform_abs"].as_array().unwrap();
    assert_eq!(refs.len(), uniform_abs.len());
    for ([a, b, c], h) in uniform_abs.iter().zip(refs) {
        let ours = eftb::report::expected_abs_uniform(*a, *b, *c);
        close(ours, g(h), 1e-9, &format!("E|U({a}, {b}) - {c}|"));
    }
    for (o, h) in stats::holm(&p).iter().zip(r["holm"].as_array().unwrap()) {
        close(*o, g(h), 1e-12, "Holm");
    }
    close(stats::aggregate_iqm(&x), g(&r["iqm"]), 1e-12, "IQM");
    close(stats::aggregate_mean(&x), g(&r["mean"]), 1e-12, "mean");
    close(
        stats::probability_of_improvement(&x, &y),
        g(&r["poi"]),
        1e-12,
        "P(X > Y)",
    );
    for (o, h) in stats::performance_profile(&x, &taus)
        .iter()
        .zip(r["profile"].as_array().unwrap())
    {
        close(*o, g(h), 1e-12, "performance profile");
    }
    // Bootstrap intervals: both sides are Monte-Carlo estimates; they agree within a few
    // percent of the interval's width.
    let check_ci = |e: stats::Estimate, key: &str| {
        let (lo, hi) = (g(&r[key][0]), g(&r[key][1]));
        let width = hi - lo;
        assert!(width > 0.0);
        close(e.low, lo, 0.05 * width, &format!("{key} low"));
        close(e.high, hi, 0.05 * width, &format!("{key} high"));
    };
    check_ci(
        stats::stratified_bootstrap(&x, stats::aggregate_iqm, 0.95, reps, 1),
        "iqm_ci",
    );
    check_ci(
        stats::stratified_bootstrap(&x, stats::aggregate_mean, 0.95, reps, 2),
        "mean_ci",
    );
    check_ci(
        stats::probability_of_improvement_interval(&x, &y, 0.95, reps, 3),
        "poi_ci",
    );
    // marl-eval read the JSON and gives back our scores as (runs x tasks) matrices.
    let me = &r["marl_eval"];
    assert!(
        me["valid"].as_bool().unwrap(),
        "marl-eval's diagnosis: {me}"
    );
    assert_eq!(me["steps"].as_u64(), Some(1));
    for m in ["proposed", "fce", "without"] {
        let mat = me["return"][m].as_array().unwrap();
        assert_eq!(mat.len(), 3, "runs of {m}");
        for (seed, row) in mat.iter().enumerate() {
            for (t, n) in [1u64, 2].iter().enumerate() {
                let ours = data
                    .scores
                    .iter()
                    .find(|s| s.method == m && s.n == *n && s.seed == seed as u64)
                    .unwrap()
                    .focal;
                close(
                    ours,
                    g(&row[t]),
                    1e-9,
                    &format!("marl-eval matrix {m} seed {seed} n {n}"),
                );
            }
        }
    }
}

/// The report's `aggregate.csv` and `profiles.csv` of a real suite folder against rliable on
/// the same scores (`tests/common/report_suite.rs`; the scores themselves are recomputed from
/// the runs' files in `tests/report_outputs.rs`).
#[test]
fn report_aggregates_match_rliable() {
    let Some(py) = python_or_skip() else {
        return;
    };
    let (_, rep) = common::report_suite::folder();
    let scores = common::report_suite::rows(&rep.join("scores.csv"));
    let matrix = |m: &str| -> Vec<Vec<f64>> {
        (0..3)
            .map(|seed| {
                ["1", "2"]
                    .iter()
                    .map(|n| {
                        let r = scores
                            .iter()
                            .find(|r| {
                                r["method"] == m
                                    && r["n"] == *n
                                    && r["seed"] == seed.to_string()
                                    && (m != "proposed" || r["noise"] == "0")
                            })
                            .unwrap();
                        r["focal_return"].parse().unwrap()
                    })
                    .collect()
            })
            .collect()
    };
    let aggregates = common::report_suite::rows(&rep.join("aggregate.csv"));
    let profiles = common::report_suite::rows(&rep.join("profiles.csv"));
    let reference = matrix("without");
    let num =
        |r: &std::collections::BTreeMap<String, String>, k: &str| -> f64 { r[k].parse().unwrap() };
    // One method: each check_stats.py call imports rliable and marl-eval (seconds).
    for m in ["proposed"] {
        let x = matrix(m);
        let agg = aggregates.iter().find(|r| r["method"] == m).unwrap();
        let taus: Vec<f64> = profiles
            .iter()
            .filter(|r| r["method"] == m)
            .map(|r| num(r, "tau"))
            .collect();
        let req = serde_json::json!({ "x": x, "y": reference, "taus": taus, "reps": 5000 });
        let r = check_stats(&py, &req);
        let g = |v: &serde_json::Value| v.as_f64().unwrap();
        close(num(agg, "iqm"), g(&r["iqm"]), 1e-9, &format!("{m} IQM"));
        close(num(agg, "mean"), g(&r["mean"]), 1e-9, &format!("{m} mean"));
        close(
            num(agg, "p_improvement"),
            g(&r["poi"]),
            1e-9,
            &format!("{m} P(X > Y)"),
        );
        for (k, key) in [
            ("iqm", "iqm_ci"),
            ("mean", "mean_ci"),
            ("p_improvement", "poi_ci"),
        ] {
            // Both are Monte-Carlo estimates over 3 runs per task (few distinct resamples):
            // within a tenth of rliable's interval width.
            let (lo, hi) = (g(&r[key][0]), g(&r[key][1]));
            let tol = 0.1 * (hi - lo).max(1e-9);
            close(
                num(agg, &format!("{k}_low")),
                lo,
                tol,
                &format!("{m} {key} low"),
            );
            close(
                num(agg, &format!("{k}_high")),
                hi,
                tol,
                &format!("{m} {key} high"),
            );
        }
        let ours: Vec<f64> = profiles
            .iter()
            .filter(|r| r["method"] == m)
            .map(|r| num(r, "fraction_above"))
            .collect();
        for (o, h) in ours.iter().zip(r["profile"].as_array().unwrap()) {
            close(*o, g(h), 1e-12, &format!("{m} performance profile"));
        }
    }
}
