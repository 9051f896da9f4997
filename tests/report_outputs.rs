//! Every output of `eftb report`, recomputed from the runs' own files (`run.json`, `eval.csv`,
//! `train.csv`, `infer.csv`) with the `stats::` functions, without the report's loader: the
//! scores, the method x n table, the paired tests, the aggregates, the performance profiles,
//! the learning curves, the inference curves and convergence counts, the noise study, and the
//! Markdown and HTML that show them. (The aggregates against rliable itself:
//! `tests/stats_python.rs`.)

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use common::report_suite::{folder, rows, runs};
use eftb::stats;

type Row = BTreeMap<String, String>;

fn num(r: &Row, k: &str) -> f64 {
    r[k].parse()
        .unwrap_or_else(|_| panic!("column {k}: `{}` in {r:?}", r[k]))
}

/// An empty cell is "no value".
fn opt(r: &Row, k: &str) -> Option<f64> {
    (!r[k].is_empty()).then(|| num(r, k))
}

fn close(ours: f64, report: f64, what: &str) {
    let tol = 1e-9 * ours.abs().max(1.0);
    assert!(
        (ours - report).abs() <= tol || (ours.is_nan() && report.is_nan()),
        "{what}: recomputed {ours}, report {report}"
    );
}

fn close_opt(ours: Option<f64>, report: Option<f64>, what: &str) {
    match (ours, report) {
        (Some(a), Some(b)) => close(a, b, what),
        (None, None) => {}
        _ => panic!("{what}: recomputed {ours:?}, report {report:?}"),
    }
}

/// One evaluation run as read from its own files.
#[derive(Clone, Debug)]
struct Eval {
    id: String,
    method: String,
    n: u64,
    noise: f64,
    seed: u64,
    /// Agent 0's return per evaluation society, by society seed.
    focal: Vec<f64>,
    /// Every agent's return.
    all: Vec<f64>,
}

fn evals(dir: &Path) -> Vec<Eval> {
    runs(dir)
        .into_iter()
        .filter(|(_, run, _)| run["job"]["kind"] == "eval")
        .map(|(id, run, path)| {
            let job = &run["job"];
            let mut focal: BTreeMap<u64, f64> = BTreeMap::new();
            let mut all = Vec::new();
            for r in rows(&path.join("eval.csv")) {
                let v = num(&r, "return");
                all.push(v);
                if r["agent"] == "0" {
                    assert!(focal.insert(r["seed"].parse().unwrap(), v).is_none());
                }
            }
            Eval {
                id,
                method: job["method"].as_str().unwrap().to_string(),
                n: job["groups"].as_u64().unwrap(),
                noise: job["noise"].as_f64().unwrap(),
                seed: run["seed"].as_u64().unwrap(),
                focal: focal.into_values().collect(),
                all,
            }
        })
        .collect()
}

/// The evaluations the tables use: `proposed` at its lowest noise level, the others as run.
fn main_evals(dir: &Path) -> Vec<Eval> {
    let es = evals(dir);
    let low = es
        .iter()
        .filter(|e| e.method == "proposed")
        .map(|e| e.noise)
        .fold(f64::INFINITY, f64::min);
    es.into_iter()
        .filter(|e| e.method != "proposed" || e.noise == low)
        .collect()
}

fn score(e: &Eval) -> f64 {
    stats::mean(&e.focal)
}

const REFERENCE: &str = "without";
/// The EFT methods and `td3`, the learner retrained per n and evaluated as its own method.
const METHODS: [&str; 5] = ["proposed", "fce", "without", "oracle", "td3"];

#[test]
fn scores_csv_is_each_evaluation_runs_mean_return() {
    let (dir, rep) = folder();
    let es = evals(dir);
    let got = rows(&rep.join("scores.csv"));
    assert_eq!(got.len(), es.len(), "one row per evaluation run");
    assert_eq!(
        es.len(),
        3 * 2 * (4 + 2),
        "3 seeds x 2 n x (fce, without, oracle, td3 + proposed at 2 noises)"
    );
    for e in &es {
        let r = got
            .iter()
            .find(|r| r["run"] == e.id)
            .expect("a row per run");
        assert_eq!((&r["method"], num(r, "n")), (&e.method, e.n as f64));
        assert_eq!(num(r, "seed"), e.seed as f64);
        assert_eq!(num(r, "eval_seeds"), 3.0);
        close(score(e), num(r, "focal_return"), &e.id);
        close(stats::mean(&e.all), num(r, "mean_return"), &e.id);
    }
}

/// Holm's step-down adjustment, written out: the i-th smallest p times (m - i), running
/// maximum, capped at 1.
fn holm(p: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..p.len()).collect();
    idx.sort_by(|a, b| p[*a].total_cmp(&p[*b]));
    let mut out = vec![0.0; p.len()];
    let mut run = 0.0f64;
    for (rank, &i) in idx.iter().enumerate() {
        run = run.max((p[i] * (p.len() - rank) as f64).min(1.0));
        out[i] = run;
    }
    out
}

#[test]
fn table_csv_recomputed() {
    let (dir, rep) = folder();
    let es = main_evals(dir);
    let got = rows(&rep.join("table.csv"));
    assert_eq!(got.len(), 5 * 2);
    let xs = |m: &str, n: u64| -> Vec<f64> {
        es.iter()
            .filter(|e| e.method == m && e.n == n)
            .map(score)
            .collect()
    };
    let mut tested = Vec::new();
    for r in &got {
        let (m, n) = (r["method"].as_str(), num(r, "n") as u64);
        let s = stats::ci95(&xs(m, n));
        assert_eq!(s.n, 3, "three training seeds");
        assert_eq!(r["reference"], REFERENCE);
        close(s.mean, num(r, "mean"), "mean");
        close(s.std, num(r, "std"), "std");
        close(s.low(), num(r, "ci95_low"), "low");
        close(s.high(), num(r, "ci95_high"), "high");
        let w = (m != REFERENCE)
            .then(|| stats::welch_t_test(&xs(m, n), &xs(REFERENCE, n)))
            .flatten();
        close_opt(w.map(|w| w.t), opt(r, "welch_t"), "Welch t");
        close_opt(w.map(|w| w.df), opt(r, "welch_df"), "Welch df");
        close_opt(w.map(|w| w.p), opt(r, "p"), "Welch p");
        if let Some(w) = w {
            tested.push((r, w.p));
        }
        let best = METHODS
            .iter()
            .map(|m| stats::mean(&xs(m, n)))
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(r["best"], (s.mean == best).to_string());
    }
    let adj = holm(&tested.iter().map(|t| t.1).collect::<Vec<_>>());
    for ((r, _), a) in tested.iter().zip(adj) {
        close(a, num(r, "p_holm"), "Holm");
        assert_eq!(r["significant"], (a < 0.05).to_string());
    }
}

/// `paper.csv`: each published number of the suite beside `table.csv`'s cell of the same method
/// and n, the difference, and whether it lies inside the interval; the report shows the table.
#[test]
fn paper_csv_is_the_published_numbers_beside_table_csv() {
    let (_, rep) = folder();
    let table = rows(&rep.join("table.csv"));
    let got = rows(&rep.join("paper.csv"));
    let published = [
        ("proposed", 1, 1.5),
        ("proposed", 2, -2.0),
        ("td3", 1, 0.25),
        ("td3", 2, 0.5),
    ];
    assert_eq!(got.len(), published.len());
    for (m, n, p) in published {
        let r = got
            .iter()
            .find(|r| r["method"] == m && num(r, "n") as u64 == n)
            .unwrap_or_else(|| panic!("{m} n {n} in paper.csv"));
        let t = table
            .iter()
            .find(|r| r["method"] == m && num(r, "n") as u64 == n)
            .expect("the same cell in table.csv");
        assert_eq!(num(r, "paper"), p);
        assert_eq!(r["seeds"], "3");
        close(num(t, "mean"), num(r, "mean"), "mean");
        close(num(t, "ci95_low"), num(r, "low"), "low");
        close(num(t, "ci95_high"), num(r, "high"), "high");
        close(num(t, "mean") - p, num(r, "diff"), "diff");
        let inside = num(t, "ci95_low") <= p && p <= num(t, "ci95_high");
        assert_eq!(r["paper_inside"], inside.to_string());
    }
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(
        md.contains("ours beside the paper's numbers"),
        "the report has the table"
    );
}

#[test]
fn paired_csv_recomputed() {
    let (dir, rep) = folder();
    let es = main_evals(dir);
    let got = rows(&rep.join("paired.csv"));
    assert_eq!(got.len(), 3 * 2, "proposed, fce, oracle at two n");
    let find = |m: &str, n: u64, seed: u64| {
        es.iter()
            .find(|e| e.method == m && e.n == n && e.seed == seed)
            .unwrap()
    };
    let (mut p_t, mut p_w) = (Vec::new(), Vec::new());
    for r in &got {
        let (m, n) = (r["method"].as_str(), num(r, "n") as u64);
        assert_eq!(
            (r["unit"].as_str(), num(r, "units")),
            ("training_seed", 3.0)
        );
        // Per training seed: the mean over its societies of the method minus the reference.
        let (mut x, mut y, mut all_x, mut all_y) = (vec![], vec![], vec![], vec![]);
        for seed in 0..3 {
            let (a, b) = (find(m, n, seed), find(REFERENCE, n, seed));
            x.push(stats::mean(&a.focal));
            y.push(stats::mean(&b.focal));
            all_x.extend(&a.focal);
            all_y.extend(&b.focal);
        }
        let d: Vec<f64> = x.iter().zip(&y).map(|(a, b)| a - b).collect();
        assert_eq!(num(r, "pairs"), 9.0, "3 seeds x 3 societies");
        let s = stats::ci95(&d);
        close(s.mean, num(r, "mean_diff"), "mean diff");
        close(s.low(), num(r, "ci95_low"), "low");
        close(s.high(), num(r, "ci95_high"), "high");
        close(stats::median(&d), num(r, "median_diff"), "median");
        close(stats::mean(&d), num(r, "seed_mean_diff"), "seed-level mean");
        let t = stats::paired_t_test(&x, &y);
        close_opt(t.map(|t| t.t), opt(r, "t"), "paired t");
        close_opt(t.map(|t| t.df), opt(r, "df"), "df");
        close_opt(t.map(|t| t.p), opt(r, "p"), "paired p");
        let w = stats::wilcoxon_signed_rank(&d);
        close_opt(w.map(|w| w.statistic), opt(r, "wilcoxon_statistic"), "W");
        close_opt(w.map(|w| w.p), opt(r, "wilcoxon_p"), "Wilcoxon p");
        let all = stats::paired_t_test(&all_x, &all_y);
        close_opt(all.map(|t| t.p), opt(r, "pairs_t_p"), "p over all pairs");
        let per_seed: Vec<String> = d
            .iter()
            .enumerate()
            .map(|(s, v)| format!("s{s}:{v}"))
            .collect();
        assert_eq!(r["seed_mean_diffs"].split(';').count(), per_seed.len());
        if let Some(t) = t {
            p_t.push((r, t.p));
        }
        if let Some(w) = w {
            p_w.push((r, w.p));
        }
    }
    for (tests, col) in [(&p_t, "p_holm"), (&p_w, "wilcoxon_p_holm")] {
        let adj = holm(&tests.iter().map(|t| t.1).collect::<Vec<_>>());
        for ((r, _), a) in tests.iter().zip(adj) {
            close(a, num(r, col), col);
        }
    }
}

/// `runs x tasks` of a method: rows the training seeds, columns the n levels.
fn matrix(es: &[Eval], m: &str) -> Vec<Vec<f64>> {
    (0..3)
        .map(|seed| {
            [1, 2]
                .iter()
                .map(|n| {
                    score(
                        es.iter()
                            .find(|e| e.method == m && e.n == *n && e.seed == seed)
                            .unwrap(),
                    )
                })
                .collect()
        })
        .collect()
}

/// scipy's `trim_mean(x, 0.25)` of the flattened scores (rliable's IQM): cut
/// `floor(0.25 len)` from each end of the sorted values.
fn iqm(m: &[Vec<f64>]) -> f64 {
    let mut v: Vec<f64> = m.iter().flatten().copied().collect();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    stats::mean(&v[cut..v.len() - cut])
}

/// rliable's probability of improvement: per task, P(X > Y) + P(X = Y) / 2 over all pairs of
/// runs, averaged over the tasks.
fn poi(x: &[Vec<f64>], y: &[Vec<f64>]) -> f64 {
    let tasks = x[0].len();
    let per_task = (0..tasks).map(|t| {
        let mut s = 0.0;
        for a in x {
            for b in y {
                s += if a[t] > b[t] {
                    1.0
                } else if a[t] == b[t] {
                    0.5
                } else {
                    0.0
                };
            }
        }
        s / (x.len() * y.len()) as f64
    });
    per_task.sum::<f64>() / tasks as f64
}

#[test]
fn aggregate_csv_recomputed() {
    let (dir, rep) = folder();
    let es = main_evals(dir);
    let got = rows(&rep.join("aggregate.csv"));
    assert_eq!(got.len(), 5);
    let reference = matrix(&es, REFERENCE);
    for r in &got {
        let m = r["method"].as_str();
        let x = matrix(&es, m);
        assert_eq!((num(r, "runs"), num(r, "tasks")), (3.0, 2.0));
        close(iqm(&x), num(r, "iqm"), "IQM");
        close(
            stats::mean(&x.iter().flatten().copied().collect::<Vec<_>>()),
            num(r, "mean"),
            "mean",
        );
        // The intervals: the stratified bootstrap, seeded by the data.
        let rows_: Vec<&[f64]> = x.iter().map(Vec::as_slice).collect();
        let seed = stats::data_seed(eftb::report::SEED, &rows_);
        let reps = eftb::report::REPS;
        let b = stats::stratified_bootstrap(&x, stats::aggregate_iqm, 0.95, reps, seed);
        close(b.low, num(r, "iqm_low"), "IQM low");
        close(b.high, num(r, "iqm_high"), "IQM high");
        assert!(b.low <= num(r, "iqm") && num(r, "iqm") <= b.high);
        let b = stats::stratified_bootstrap(&x, stats::aggregate_mean, 0.95, reps, seed ^ 1);
        close(b.low, num(r, "mean_low"), "mean low");
        close(b.high, num(r, "mean_high"), "mean high");
        if m == REFERENCE {
            assert_eq!(r["p_improvement"], "", "none for the reference itself");
        } else {
            close(poi(&x, &reference), num(r, "p_improvement"), "P(X > Y)");
            let lo = num(r, "p_improvement_low");
            assert!((0.0..=num(r, "p_improvement")).contains(&lo), "{r:?}");
        }
    }
}

#[test]
fn profiles_csv_recomputed() {
    let (dir, rep) = folder();
    let es = main_evals(dir);
    let got = rows(&rep.join("profiles.csv"));
    assert_eq!(got.len(), 5 * 41, "41 taus per method");
    let all: Vec<f64> = es.iter().map(score).collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for m in METHODS {
        let x: Vec<f64> = matrix(&es, m).into_iter().flatten().collect();
        let mine: Vec<&Row> = got.iter().filter(|r| r["method"] == m).collect();
        for (i, r) in mine.iter().enumerate() {
            let tau = lo + (hi - lo) * i as f64 / 40.0;
            close(tau, num(r, "tau"), "tau");
            let above = x.iter().filter(|v| **v > tau).count() as f64 / x.len() as f64;
            close(above, num(r, "fraction_above"), &format!("{m} above {tau}"));
        }
    }
}

#[test]
fn curves_csv_recomputed() {
    let (dir, rep) = folder();
    let got = rows(&rep.join("curves.csv"));
    // td3 is trained once per n: its curve is over those six runs.
    for (learner, n_runs) in [("eft", 3), ("td3", 6)] {
        let curves: Vec<Vec<Row>> = runs(dir)
            .into_iter()
            .filter(|(_, run, _)| run["job"]["kind"] == "train" && run["job"]["algo"] == learner)
            .map(|(_, _, p)| rows(&p.join("train.csv")))
            .collect();
        assert_eq!(curves.len(), n_runs, "{learner}");
        let len = curves[0].len();
        assert_eq!(len, 30);
        // 30 episodes: a window of max(30 / 20, 1) = 1 episode, a stride of 1.
        let mine: Vec<&Row> = got.iter().filter(|r| r["learner"] == learner).collect();
        assert_eq!(mine.len(), len);
        for (e, r) in mine.iter().enumerate() {
            let xs: Vec<f64> = curves.iter().map(|c| num(&c[e], "mean_return")).collect();
            let s = stats::ci95(&xs);
            assert_eq!(r["episode"], curves[0][e]["episode"]);
            close(s.mean, num(r, "mean_return"), "curve mean");
            close(s.low(), num(r, "ci95_low"), "curve low");
            close(s.high(), num(r, "ci95_high"), "curve high");
            let frames = stats::mean(
                &curves
                    .iter()
                    .map(|c| num(&c[e], "env_steps"))
                    .collect::<Vec<_>>(),
            );
            close(frames, num(r, "frames"), "frames");
            assert_eq!(r["runs"], n_runs.to_string());
        }
    }
}

#[test]
fn eval_curves_csv_recomputed() {
    let (dir, rep) = folder();
    let got = rows(&rep.join("eval_curves.csv"));
    for (learner, n_runs) in [("eft", 3), ("td3", 6)] {
        let evals: Vec<Vec<Row>> = runs(dir)
            .into_iter()
            .filter(|(_, run, _)| run["job"]["kind"] == "train" && run["job"]["algo"] == learner)
            .map(|(_, _, p)| rows(&p.join("train_eval.csv")))
            .collect();
        assert_eq!(evals.len(), n_runs, "{learner}");
        // Every 12 of 30 episodes, then the final policy: after episodes 12, 24 and 30.
        for e in &evals {
            let at: Vec<&str> = e.iter().map(|r| r["episode"].as_str()).collect();
            assert_eq!(at, ["12", "24", "30"], "{learner}");
            assert!(e.iter().all(|r| r["eval_episodes"] == "3"));
        }
        let mine: Vec<&Row> = got.iter().filter(|r| r["learner"] == learner).collect();
        assert_eq!(mine.len(), 3, "{learner}");
        for (k, r) in mine.iter().enumerate() {
            let xs: Vec<f64> = evals.iter().map(|c| num(&c[k], "mean_return")).collect();
            let s = stats::ci95(&xs);
            assert_eq!(r["episode"], evals[0][k]["episode"]);
            close(s.mean, num(r, "mean_return"), "eval mean");
            close(s.low(), num(r, "ci95_low"), "eval low");
            close(s.high(), num(r, "ci95_high"), "eval high");
            let frames = stats::mean(
                &evals
                    .iter()
                    .map(|c| num(&c[k], "frames"))
                    .collect::<Vec<_>>(),
            );
            close(frames, num(r, "frames"), "eval frames");
            assert_eq!(r["runs"], n_runs.to_string());
        }
    }
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    let html = std::fs::read_to_string(rep.join("report.html")).unwrap();
    assert!(
        md.contains("`eft`: final evaluation return") && html.contains("final evaluation return")
    );
    assert!(html.contains("evaluation return during training"));
}

/// One inference run as read from its own files.
struct Infer {
    steps: u64,
    noise: f64,
    seed: u64,
    truth: Vec<f64>,
    /// `(iteration, l1, estimate)` per row.
    rows: Vec<(u64, f64, Vec<f64>)>,
}

fn infers(dir: &Path) -> Vec<Infer> {
    runs(dir)
        .into_iter()
        .filter(|(_, run, _)| run["job"]["kind"] == "infer")
        .map(|(_, run, p)| {
            let job = &run["job"];
            let truth: Vec<f64> = job["character"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let rows = rows(&p.join("infer.csv"))
                .iter()
                .map(|r| {
                    let c = (1..=truth.len())
                        .map(|k| num(r, &format!("c_{k}")))
                        .collect();
                    (num(r, "iteration") as u64, num(r, "l1"), c)
                })
                .collect();
            Infer {
                steps: job["steps"].as_u64().unwrap(),
                noise: job["noise"].as_f64().unwrap(),
                seed: run["seed"].as_u64().unwrap(),
                truth,
                rows,
            }
        })
        .collect()
}

const LOW: [f64; 2] = [0.0, 0.0];
const HIGH: [f64; 2] = [1.0, 2.0];

#[test]
fn infer_l1_csv_recomputed() {
    let (dir, rep) = folder();
    let ins = infers(dir);
    assert_eq!(
        ins.len(),
        3 * 2 * 2 * 2,
        "3 seeds x 2 characters x 2 T x 2 noise levels"
    );
    let got = rows(&rep.join("infer_l1.csv"));
    for t in [10u64, 20] {
        for noise in [0.0, 0.2] {
            let g: Vec<&Infer> = ins
                .iter()
                .filter(|i| i.steps == t && i.noise == noise)
                .collect();
            let mine: Vec<&Row> = got
                .iter()
                .filter(|r| num(r, "steps") == t as f64 && num(r, "noise") == noise)
                .collect();
            assert_eq!(mine.len(), 40, "40 iterations, stride 1");
            for (i, r) in mine.iter().enumerate() {
                let xs: Vec<f64> = g.iter().map(|x| x.rows[i].1).collect();
                let s = stats::t_interval_within(&xs, 0.95, 0.0, f64::INFINITY);
                assert_eq!(num(r, "iteration") as u64, g[0].rows[i].0);
                close(stats::mean(&xs), num(r, "mean_l1"), "mean L1");
                close(s.low(), num(r, "ci95_low"), "L1 low");
                assert!(num(r, "ci95_low") >= 0.0, "an L1 is at least 0");
                close(s.high(), num(r, "ci95_high"), "L1 high");
                assert_eq!(r["runs"], "6");
            }
        }
    }
}

#[test]
fn infer_reach_csv_recomputed() {
    let (dir, rep) = folder();
    let ins = infers(dir);
    let got = rows(&rep.join("infer_reach.csv"));
    assert_eq!(got.len(), 4);
    for r in &got {
        let (t, noise) = (num(r, "steps") as u64, num(r, "noise"));
        let g: Vec<&Infer> = ins
            .iter()
            .filter(|i| i.steps == t && i.noise == noise)
            .collect();
        assert_eq!(num(r, "runs"), g.len() as f64);
        for (thr, strict, reached, first, ended) in [
            (
                5e-4,
                false,
                "reached",
                "first_iteration_mean",
                "ended_below",
            ),
            (
                0.05,
                true,
                "ours_reached",
                "ours_first_iteration_mean",
                "ours_ended_below",
            ),
        ] {
            let hit = |l: f64| if strict { l < thr } else { l <= thr };
            let firsts: Vec<f64> = g
                .iter()
                .filter_map(|i| i.rows.iter().find(|x| hit(x.1)).map(|x| x.0 as f64))
                .collect();
            assert_eq!(num(r, reached), firsts.len() as f64, "{reached}");
            let end = g.iter().filter(|i| hit(i.rows.last().unwrap().1)).count();
            assert_eq!(num(r, ended), end as f64, "{ended}");
            close_opt(
                (!firsts.is_empty()).then(|| stats::mean(&firsts)),
                opt(r, first),
                first,
            );
        }
        let w = stats::wilson(num(r, "reached") as usize, g.len(), 0.95).unwrap();
        close(w.low, num(r, "reached_share_ci95_low"), "Wilson low");
        close(w.high, num(r, "reached_share_ci95_high"), "Wilson high");
        // The box centre's L1 and a uniform guess's expected L1, exactly, per component.
        let centre: Vec<f64> = g
            .iter()
            .map(|i| {
                (0..2)
                    .map(|k| (i.truth[k] - (LOW[k] + HIGH[k]) / 2.0).abs())
                    .sum()
            })
            .collect();
        close(
            stats::mean(&centre),
            num(r, "chance_centre_l1"),
            "centre L1",
        );
        let uniform: Vec<f64> = g
            .iter()
            .map(|i| {
                (0..2)
                    .map(|k| {
                        let (a, b, c) = (LOW[k], HIGH[k], i.truth[k]);
                        ((c - a).powi(2) + (b - c).powi(2)) / (2.0 * (b - a))
                    })
                    .sum()
            })
            .collect();
        close(
            stats::mean(&uniform),
            num(r, "chance_uniform_l1"),
            "uniform L1",
        );
    }
}

/// `100 (1 - mean_k |c_hat_k - c_k| / |c_k|)`, the error of a true 0 counted absolutely.
fn accuracy(truth: &[f64], guess: &[f64]) -> f64 {
    let errs: Vec<f64> = truth
        .iter()
        .zip(guess)
        .map(|(c, h)| {
            if *c == 0.0 {
                (h - c).abs()
            } else {
                (h - c).abs() / c.abs()
            }
        })
        .collect();
    100.0 * (1.0 - stats::mean(&errs))
}

#[test]
fn noise_csv_recomputed() {
    let (dir, rep) = folder();
    let ins = infers(dir);
    let es = evals(dir);
    let got = rows(&rep.join("noise.csv"));
    let levels: BTreeSet<u64> = [0.0f64, 0.1, 0.2].iter().map(|x| x.to_bits()).collect();
    assert_eq!(
        got.len(),
        levels.len(),
        "the inference and evaluation noise levels"
    );
    for r in &got {
        let noise = num(r, "noise");
        // Accuracy at the largest T.
        let used: Vec<&Infer> = ins
            .iter()
            .filter(|i| i.steps == 20 && i.noise == noise)
            .collect();
        let acc: Vec<f64> = used
            .iter()
            .map(|i| accuracy(&i.truth, &i.rows.last().unwrap().2))
            .collect();
        assert_eq!(num(r, "accuracy_runs"), acc.len() as f64);
        if acc.is_empty() {
            assert_eq!(r["accuracy_mean"], "");
        } else {
            let s = stats::t_interval_within(&acc, 0.95, f64::NEG_INFINITY, 100.0);
            close(s.mean, num(r, "accuracy_mean"), "accuracy");
            close(s.high(), num(r, "accuracy_ci95_high"), "accuracy high");
            assert!(num(r, "accuracy_ci95_high") <= 100.0);
            let by_seed: Vec<f64> = (0..3)
                .map(|seed| {
                    let a: Vec<f64> = used
                        .iter()
                        .filter(|i| i.seed == seed)
                        .map(|i| accuracy(&i.truth, &i.rows.last().unwrap().2))
                        .collect();
                    stats::mean(&a)
                })
                .collect();
            close(
                stats::mean(&by_seed),
                num(r, "seed_accuracy_mean"),
                "seed-level accuracy",
            );
            assert_eq!(r["seeds"], "3");
            let centre: Vec<f64> = used
                .iter()
                .map(|i| accuracy(&i.truth, &[0.5, 1.0]))
                .collect();
            close(
                stats::mean(&centre),
                num(r, "chance_centre_accuracy"),
                "centre accuracy",
            );
        }
        // The proposed return: each seed's score averaged over the n levels, then over seeds.
        let seeds: Vec<f64> = (0..3)
            .filter_map(|seed| {
                let xs: Vec<f64> = es
                    .iter()
                    .filter(|e| e.method == "proposed" && e.noise == noise && e.seed == seed)
                    .map(score)
                    .collect();
                (!xs.is_empty()).then(|| stats::mean(&xs))
            })
            .collect();
        assert_eq!(num(r, "return_runs"), seeds.len() as f64);
        if !seeds.is_empty() {
            let s = stats::ci95(&seeds);
            close(s.mean, num(r, "proposed_return_mean"), "proposed return");
            close(s.low(), num(r, "proposed_return_ci95_low"), "proposed low");
        }
    }
}

/// The Markdown and the HTML show the table's numbers, and the same cells.
#[test]
fn markdown_and_html_show_the_csv_numbers() {
    let (_, rep) = folder();
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    let html = std::fs::read_to_string(rep.join("report.html")).unwrap();
    for r in rows(&rep.join("table.csv")) {
        let s = stats::Summary {
            n: 3,
            mean: num(&r, "mean"),
            std: num(&r, "std"),
            half_width: num(&r, "mean") - num(&r, "ci95_low"),
            level: 0.95,
            range: (f64::NEG_INFINITY, f64::INFINITY),
        };
        let text = s.mean_pm(eftb::report::svg::fmt_num);
        assert!(md.contains(&text), "report.md lacks {text}");
        assert!(html.contains(&text), "report.html lacks {text}");
    }
    for r in rows(&rep.join("aggregate.csv")) {
        let text = eftb::report::svg::fmt_num(num(&r, "iqm"));
        assert!(md.contains(&text) && html.contains(&text), "IQM {text}");
    }
    // Every table cell of the Markdown is a cell of the HTML, rendered.
    let md_cells: Vec<String> = md
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("|---"))
        .flat_map(|l| {
            l.trim_matches('|')
                .split(" | ")
                .map(|c| eftb::report::html::inline(c.trim()))
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(md_cells.len() > 100, "{}", md_cells.len());
    for c in &md_cells {
        assert!(
            html.contains(&format!("<td>{c}</td>")) || html.contains(&format!("<th>{c}</th>")),
            "report.html lacks the cell {c}"
        );
    }
    // What only the Markdown used to have: the final training returns.
    assert!(md.contains("final training return") && html.contains("final training return"));
    assert_eq!(md.matches("## line").count(), 1);
    assert_eq!(html.matches("<h2>line").count(), 1);
    // One inference curve per noise level (the suite infers at noise 0 and 0.2).
    for noise in ["0", "0.2"] {
        assert_eq!(
            html.matches(&format!("line: inference L1 (noise {noise})</text>"))
                .count(),
            1,
            "noise {noise}"
        );
    }
}

#[test]
fn the_html_loads_in_chromium_without_a_console_message() {
    let (_, rep) = folder();
    let page = rep.join("report.html");
    let Some((console, dom)) = common::browser::open(&page) else {
        return;
    };
    assert!(
        console.is_empty(),
        "console of {}:\n{}",
        page.display(),
        console.join("\n")
    );
    // Every table and plot of the file is in the page Chromium built.
    let html = std::fs::read_to_string(&page).unwrap();
    for tag in ["<table", "<svg", "<h2"] {
        assert_eq!(dom.matches(tag).count(), html.matches(tag).count(), "{tag}");
    }
    assert!(html.matches("<svg").count() > 5);
}
