//! `eftb diversity` through the command line: the tables' shapes, eta^2 recomputed from
//! `per_character.csv`, the swap-regret diagonal against the per-character return, oracle − fce
//! against `eftb eval`, the same bits on one and two threads, and refused inputs.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A path `name` inside this test binary's own temporary folder.
fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("eftb-diversity-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn eftb(args: &[&str], threads: &str) -> std::process::Output {
    common::run(args, Some(threads), None)
}

fn ok(args: &[&str]) -> String {
    let out = eftb(args, "2");
    assert!(
        out.status.success(),
        "eftb {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Exit status 2 and an error naming `needles`.
fn refused(args: &[&str], needles: &[&str]) {
    let out = eftb(args, "2");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "eftb {args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "eftb {args:?}: `{n}` missing from: {err}");
    }
}

/// A multi-character checkpoint trained a few hundred steps on `env`.
fn train(env: &str, algo: &str, name: &str, extra: &[&str]) -> String {
    let dir = tmp(name);
    let mut args = vec![
        "train",
        "--env",
        env,
        "--algo",
        algo,
        "--episodes",
        "2",
        "--seed",
        "3",
        "--config",
        "learning_starts=50",
        "--config",
        "batch_size=16",
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(&args);
    dir.join("checkpoint.json").to_str().unwrap().to_string()
}

fn ring_checkpoint() -> &'static str {
    static CK: OnceLock<String> = OnceLock::new();
    CK.get_or_init(|| {
        let space = concat!(env!("CARGO_MANIFEST_DIR"), "/results/driving/space.json");
        train(
            "driving/ring",
            "eft",
            "ring",
            &["--steps", "150", "--space", &format!("@{space}")],
        )
    })
}

struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(p: &Path) -> Self {
        let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        Self { header, rows }
    }

    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }

    fn f(&self, row: usize, name: &str) -> f64 {
        self.rows[row][self.col(name)].parse().unwrap()
    }
}

fn eta2(groups: &BTreeMap<usize, Vec<f64>>) -> Option<f64> {
    let all: Vec<f64> = groups.values().flatten().copied().collect();
    let grand = all.iter().sum::<f64>() / all.len() as f64;
    let total: f64 = all.iter().map(|x| (x - grand).powi(2)).sum();
    let between: f64 = groups
        .values()
        .map(|g| {
            let m = g.iter().sum::<f64>() / g.len() as f64;
            g.len() as f64 * (m - grand).powi(2)
        })
        .sum();
    (total > 0.0).then(|| between / total)
}

const MEASURES: [&str; 6] = [
    "speed",
    "speed_error",
    "follower_gap",
    "leader_gap",
    "lane_change",
    "failed_change",
];

#[test]
fn ring_tables_have_their_shapes_and_agree_with_each_other_and_with_eval() {
    let ck = ring_checkpoint();
    let out = tmp("ring-out");
    let stdout = ok(&[
        "diversity",
        "--checkpoint",
        ck,
        "--env",
        "driving/ring",
        "--placements",
        "3",
        "--steps",
        "30",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stdout.contains("eta2 of mean speed"), "{stdout}");
    // corners+centre of the 3-component box: 8 corners and the centre.
    let chars = Csv::read(&out.join("characters.csv"));
    assert_eq!(chars.header, ["index", "c_1", "c_2", "c_3"]);
    assert_eq!(chars.rows.len(), 9);
    assert_eq!(chars.rows[8][1..], ["1.75", "0.3", "0.3"]);

    let per = Csv::read(&out.join("per_character.csv"));
    let mut want = vec!["index", "c_1", "c_2", "c_3", "placement"];
    want.extend(MEASURES);
    want.extend(["return", "ceiling", "headroom", "return_share"]);
    assert_eq!(per.header, want);
    assert_eq!(per.rows.len(), 9 * 3);
    for r in 0..per.rows.len() {
        // 30 steps, nothing ends the episode early: the ceiling is c1 * 30.
        let c1 = per.f(r, "c_1");
        assert!((per.f(r, "ceiling") - 30.0 * c1).abs() < 1e-4, "row {r}");
        let h = per.f(r, "ceiling") - per.f(r, "return");
        assert!((per.f(r, "headroom") - h).abs() < 1e-6, "row {r}");
        assert!(per.f(r, "headroom") >= 0.0, "row {r}");
        for m in ["lane_change", "failed_change"] {
            let v = per.f(r, m);
            assert!((0.0..=1.0).contains(&v), "{m} {v}");
        }
        assert!(per.f(r, "speed_error") >= 0.0);
    }

    // eta^2 of each measure and of the return, recomputed from per_character.csv.
    let eta = Csv::read(&out.join("eta2.csv"));
    assert_eq!(
        eta.header,
        [
            "quantity",
            "eta2",
            "f",
            "df_between",
            "df_within",
            "p",
            "characters",
            "placements"
        ]
    );
    let quantities: Vec<&str> = eta.rows.iter().map(|r| r[0].as_str()).collect();
    let mut want: Vec<&str> = MEASURES.to_vec();
    want.extend(["return", "return_share"]);
    assert_eq!(quantities, want);
    for (i, q) in want.iter().enumerate() {
        let mut groups: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        for r in 0..per.rows.len() {
            groups
                .entry(per.f(r, "index") as usize)
                .or_default()
                .push(per.f(r, q));
        }
        let cell = &eta.rows[i][1];
        match eta2(&groups) {
            Some(e) => {
                let got: f64 = cell.parse().unwrap();
                assert!((0.0..=1.0).contains(&got), "{q}: {got}");
                assert!((got - e).abs() < 1e-9, "{q}: {got} vs {e}");
            }
            None => assert!(cell.is_empty(), "{q}: constant, eta2 `{cell}`"),
        }
        assert_eq!(eta.rows[i][3], "8");
        assert_eq!(eta.rows[i][4], "18");
    }

    // The swap-regret diagonal is the per-character return (fed = true).
    let swap = Csv::read(&out.join("swap_regret.csv"));
    assert_eq!(swap.rows.len(), 9);
    assert_eq!(swap.header.len(), 1 + 9 + 5);
    let cells = Csv::read(&out.join("swap_regret_cells.csv"));
    assert_eq!(cells.rows.len(), 81);
    for c in 0..9 {
        let own: Vec<f64> = (0..per.rows.len())
            .filter(|&r| per.f(r, "index") as usize == c)
            .map(|r| per.f(r, "return"))
            .collect();
        let mean = own.iter().sum::<f64>() / own.len() as f64;
        assert!((swap.f(c, &format!("fed_{c}")) - mean).abs() < 1e-9);
        let cell = c * 9 + c;
        assert_eq!(cells.f(cell, "true_index") as usize, c);
        assert_eq!(cells.f(cell, "fed_index") as usize, c);
        assert!((cells.f(cell, "mean") - mean).abs() < 1e-9);
        assert_eq!(cells.f(cell, "regret"), 0.0);
        let own_best = &swap.rows[c][swap.col("own_best")];
        assert!(own_best == "true" || own_best == "false");
    }
    let head = Csv::read(&out.join("headroom.csv"));
    assert_eq!(head.rows.len(), 9);
    assert!(head.f(0, "headroom_pct") >= 0.0);

    // oracle − fce at n = 2 and 3: eftb eval's numbers for the same seeds.
    let of = Csv::read(&out.join("oracle_fce.csv"));
    assert_eq!(of.rows.len(), 2);
    assert_eq!((of.f(0, "n"), of.f(1, "n")), (2.0, 3.0));
    let per_p = Csv::read(&out.join("oracle_fce_placements.csv"));
    assert_eq!(per_p.rows.len(), 2 * 3);
    for (method, column) in [("oracle", "oracle"), ("fce", "fce")] {
        let e = tmp(&format!("eval-{method}.csv"));
        ok(&[
            "eval",
            "--checkpoint",
            ck,
            "--env",
            "driving/ring",
            "--method",
            method,
            "--groups",
            "2",
            "--seeds",
            "3",
            "--steps",
            "30",
            "--out",
            e.to_str().unwrap(),
        ]);
        let ev = Csv::read(&e);
        for p in 0..3 {
            let row = (0..ev.rows.len())
                .find(|&r| ev.f(r, "seed") as usize == p && ev.f(r, "agent") == 0.0)
                .unwrap();
            let ours = per_p.f(p, column);
            assert!(
                (ev.f(row, "return") - ours).abs() < 1e-3,
                "{method} seed {p}"
            );
        }
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("eta² of mean speed"), "{summary}");
}

#[test]
fn the_same_numbers_on_one_and_two_threads() {
    let ck = ring_checkpoint();
    let list = tmp("two.json");
    std::fs::write(&list, "[[1.5, 0.1, 0.1], [2.0, 0.5, 0.5]]").unwrap();
    let list = format!("@{}", list.display());
    let run = |threads: &str| {
        let out = tmp(&format!("threads{threads}"));
        let o = eftb(
            &[
                "diversity",
                "--checkpoint",
                ck,
                "--env",
                "driving/ring",
                "--characters",
                &list,
                "--placements",
                "3",
                "--steps",
                "20",
                "--seed",
                "5",
                "--out",
                out.to_str().unwrap(),
            ],
            threads,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        [
            "per_character.csv",
            "swap_regret_cells.csv",
            "oracle_fce_placements.csv",
        ]
        .map(|f| std::fs::read_to_string(out.join(f)).unwrap())
    };
    let one = run("1");
    assert_eq!(one, run("2"));
    assert_eq!(one[0].lines().count(), 1 + 2 * 3);
}

#[test]
fn bad_inputs_are_refused_naming_the_flag() {
    let ck = ring_checkpoint();
    let out = tmp("refused");
    let base = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = [
            "diversity",
            "--checkpoint",
            ck,
            "--env",
            "driving/ring",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        if !extra.contains(&"--steps") {
            v.extend(["--steps".to_string(), "5".to_string()]);
        }
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let run = |extra: &[&str], needles: &[&str]| {
        let v = base(extra);
        let args: Vec<&str> = v.iter().map(String::as_str).collect();
        refused(&args, needles);
    };
    let short = tmp("short.json");
    std::fs::write(&short, "[[1.6, 0.2]]").unwrap();
    run(
        &["--characters", &format!("@{}", short.display())],
        &["--characters", "character 0", "2 values", "allowed 3"],
    );
    let outside = tmp("outside.json");
    std::fs::write(&outside, "[[1.6, 0.2, 0.2], [1.6, 0.9, 0.2]]").unwrap();
    run(
        &["--characters", &format!("@{}", outside.display())],
        &[
            "--characters",
            "character 1",
            "component 2 (R2)",
            "[0.1, 0.5]",
        ],
    );
    run(&["--characters", "grid:1"], &["--characters", "N >= 2"]);
    run(&["--placements", "0"], &["--placements"]);
    run(&["--steps", "5000"], &["--steps", "1..=3000"]);
    // A checkpoint of another environment.
    refused(
        &[
            "diversity",
            "--checkpoint",
            ck,
            "--env",
            "driving/ring-single",
            "--out",
            out.to_str().unwrap(),
        ],
        &["--checkpoint", "scenario id"],
    );
    // A policy without a character input.
    let td3 = train("toy/line", "td3", "td3", &[]);
    refused(
        &[
            "diversity",
            "--checkpoint",
            &td3,
            "--env",
            "toy/line",
            "--out",
            out.to_str().unwrap(),
        ],
        &["--checkpoint", "`algo` = `td3`", "character"],
    );
}

#[test]
fn mpe_gives_the_return_based_parts() {
    let ck = train("mpe/simple_spread", "eft", "spread", &["--steps", "25"]);
    let out = tmp("spread-out");
    let stdout = ok(&[
        "diversity",
        "--checkpoint",
        &ck,
        "--env",
        "mpe/simple_spread",
        "--placements",
        "2",
        "--steps",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        stdout.contains("behaviour measures unavailable"),
        "{stdout}"
    );
    let eta = Csv::read(&out.join("eta2.csv"));
    assert_eq!(eta.rows.len(), 1);
    assert_eq!(eta.rows[0][0], "return");
    let per = Csv::read(&out.join("per_character.csv"));
    let k = per.header.iter().filter(|h| h.starts_with("c_")).count();
    let m = Csv::read(&out.join("characters.csv")).rows.len();
    assert_eq!(m, (1 << k) + 1, "corners and the centre of [0, 1]^{k}");
    assert_eq!(per.rows.len(), m * 2);
    assert!(per.rows.iter().all(|r| r[per.col("ceiling")].is_empty()));
    let swap = Csv::read(&out.join("swap_regret_cells.csv"));
    assert_eq!(swap.rows.len(), m * m);
    let of = Csv::read(&out.join("oracle_fce.csv"));
    assert_eq!(of.rows.len(), 2, "simple_spread has 3 agents: n = 2 and 3");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("Behaviour measures are unavailable"),
        "{summary}"
    );
    assert!(
        summary.contains("unavailable (no reward ceiling)"),
        "{summary}"
    );
}

/// A `toy/line` (2 agents) character-conditioned checkpoint whose actor is replaced by one
/// linear layer: velocity `tanh(w . [o, c])` with `w` = `obs_w` on the observation and
/// `char_w` on the character, never boosting (proto-action `tanh(-0.5) < 0`), on the
/// character box `[0, 1] x [0, 1]`.
fn linear_toy_policy(name: &str, obs_w: [f32; 3], char_w: [f32; 2]) -> String {
    let trained = train(
        "toy/line",
        "eft",
        &format!("{name}-trained"),
        &["--steps", "10"],
    );
    let text = std::fs::read_to_string(&trained).unwrap();
    let mut ck: serde_json::Value = serde_json::from_str(&text).unwrap();
    let team = &mut ck["policy"]["teams"][0];
    let obs_dim = team["obs_dim"].as_u64().unwrap() as usize;
    let char_dim = team["char_dim"].as_u64().unwrap() as usize;
    let id_dim = team["id_dim"].as_u64().unwrap_or(0) as usize;
    assert_eq!((obs_dim, char_dim), (3, 2), "toy/line with 2 agents");
    let din = obs_dim + id_dim + char_dim;
    let mut params = vec![0.0f32; 2 * din + 2];
    params[..obs_dim].copy_from_slice(&obs_w);
    params[obs_dim + id_dim..din].copy_from_slice(&char_w);
    params[2 * din + 1] = -0.5;
    team["actor"]["sizes"] = serde_json::json!([din, 2]);
    team["actor"]["params"] = serde_json::json!(params);
    ck["character_space"] =
        serde_json::json!({"kind": "box", "low": [0.0, 0.0], "high": [1.0, 1.0]});
    let path = tmp(&format!("{name}.json"));
    std::fs::write(&path, serde_json::to_string(&ck).unwrap()).unwrap();
    path.to_str().unwrap().to_string()
}

/// Three characters differing in the `progress` weight, the `effort` weight 1.
const TOY_CHARACTERS: &str = "[[0, 1], [0.5, 1], [1, 1]]";

fn toy_run(ck: &str, name: &str, threads: &str) -> PathBuf {
    let out = tmp(name);
    let o = eftb(
        &[
            "diversity",
            "--checkpoint",
            ck,
            "--env",
            "toy/line",
            "--characters",
            TOY_CHARACTERS,
            "--placements",
            "4",
            "--steps",
            "10",
            "--seed",
            "2",
            "--out",
            out.to_str().unwrap(),
        ],
        threads,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn eta2_of(out: &Path, quantity: &str) -> String {
    let eta = Csv::read(&out.join("eta2.csv"));
    let r = eta
        .rows
        .iter()
        .position(|r| r[0] == quantity)
        .unwrap_or_else(|| panic!("no {quantity} in eta2.csv"));
    eta.rows[r][1].clone()
}

#[test]
fn eta2_is_one_for_a_character_driven_policy_and_zero_for_a_blind_one() {
    // Velocity tanh(c_1): the behaviour depends on the character only.
    let driven = linear_toy_policy("driven", [0.0; 3], [1.0, 0.0]);
    // Velocity tanh(2 (goal - x)): the character is ignored.
    let blind = linear_toy_policy("blind", [2.0, 0.0, 0.0], [0.0, 0.0]);
    let d = toy_run(&driven, "driven-out", "2");
    let b = toy_run(&blind, "blind-out", "2");
    let eta = |out: &Path, q: &str| -> f64 { eta2_of(out, q).parse().unwrap() };
    assert!(eta(&d, "velocity") > 0.999, "{}", eta(&d, "velocity"));
    // The blind policy's focal agent drives the same road whatever its character.
    assert!(eta(&b, "velocity") < 1e-6, "{}", eta(&b, "velocity"));
    assert!(eta(&b, "distance") < 1e-6, "{}", eta(&b, "distance"));
    // Nobody boosts: the measure is constant and eta^2 undefined (an empty cell).
    assert_eq!(eta2_of(&d, "boost"), "");
    // The character-driven velocity per character is tanh(c_1) exactly.
    let per = Csv::read(&d.join("per_character.csv"));
    for r in 0..per.rows.len() {
        let c1 = per.f(r, "c_1");
        assert!((per.f(r, "velocity") - c1.tanh()).abs() < 1e-6, "row {r}");
    }
    // toy/line has no reward ceiling: headroom is left empty, not invented.
    assert!(per.rows.iter().all(|r| r[per.col("headroom")].is_empty()));
    // The same bits on one thread.
    let d1 = toy_run(&driven, "driven-out-1", "1");
    for f in [
        "per_character.csv",
        "eta2.csv",
        "swap_regret_cells.csv",
        "oracle_fce_placements.csv",
    ] {
        assert_eq!(
            std::fs::read_to_string(d.join(f)).unwrap(),
            std::fs::read_to_string(d1.join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn swap_regret_is_known_where_the_answer_is() {
    // Fed c', the character-driven policy moves at v = tanh(c'_1) every step. Under the true
    // character [0, 1] only the effort -v^2 counts: the return fed c' is -10 tanh(c'_1)^2, best
    // (0) fed its own character; the regret of feeding [0.5, 1] or [1, 1] is 10 tanh(0.5)^2 or
    // 10 tanh(1)^2.
    let driven = linear_toy_policy("swap-driven", [0.0; 3], [1.0, 0.0]);
    let out = toy_run(&driven, "swap-driven-out", "2");
    let cells = Csv::read(&out.join("swap_regret_cells.csv"));
    let cell = |t: usize, f: usize| -> usize {
        (0..cells.rows.len())
            .find(|&r| {
                cells.f(r, "true_index") as usize == t && cells.f(r, "fed_index") as usize == f
            })
            .unwrap()
    };
    for (f, c1) in [(0usize, 0.0f64), (1, 0.5), (2, 1.0)] {
        let r = cell(0, f);
        let want = -10.0 * c1.tanh().powi(2);
        assert!(
            (cells.f(r, "mean") - want).abs() < 1e-4,
            "fed {f}: {}",
            cells.f(r, "mean")
        );
        assert!((cells.f(r, "regret") + want).abs() < 1e-4, "fed {f}");
    }
    let swap = Csv::read(&out.join("swap_regret.csv"));
    assert_eq!(swap.rows[0][swap.col("own_best")], "true");
    assert_eq!(swap.f(0, "best_other") as usize, 1);
    assert!((swap.f(0, "margin") - 10.0 * 0.5f64.tanh().powi(2)).abs() < 1e-4);

    // The blind policy does the same whatever it is fed: every cell of a row equals its
    // diagonal, the regret is 0 and the own character is never best by more than the interval.
    let blind = linear_toy_policy("swap-blind", [2.0, 0.0, 0.0], [0.0, 0.0]);
    let out = toy_run(&blind, "swap-blind-out", "2");
    let cells = Csv::read(&out.join("swap_regret_cells.csv"));
    assert_eq!(cells.rows.len(), 9);
    for r in 0..cells.rows.len() {
        assert_eq!(cells.f(r, "regret"), 0.0, "row {r}");
    }
    let swap = Csv::read(&out.join("swap_regret.csv"));
    for r in 0..3 {
        assert_eq!(swap.rows[r][swap.col("own_best")], "false", "row {r}");
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("| 0.0 % |"), "{summary}");
}

#[test]
fn a_failed_run_leaves_the_earlier_results_and_writes_nothing() {
    let driven = linear_toy_policy("keep", [0.0; 3], [1.0, 0.0]);
    let out = toy_run(&driven, "keep-out", "2");
    let before = std::fs::read_to_string(out.join("swap_regret_cells.csv")).unwrap();
    let bad = |dir: &Path| {
        refused(
            &[
                "diversity",
                "--checkpoint",
                &driven,
                "--env",
                "toy/line",
                "--characters",
                "[[0, 2]]",
                "--out",
                dir.to_str().unwrap(),
            ],
            &[
                "--characters",
                "character 0",
                "component 2 (effort) = 2",
                "[0, 1]",
            ],
        )
    };
    bad(&out);
    assert_eq!(
        std::fs::read_to_string(out.join("swap_regret_cells.csv")).unwrap(),
        before
    );
    let fresh = tmp("never-written");
    bad(&fresh);
    assert!(!fresh.exists());
    let parent = out.parent().unwrap();
    let leftovers: Vec<String> = std::fs::read_dir(parent)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".partial-") || n.contains(".old-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// driving/ring-eftm (v* a character component, one learning vehicle among 20 humans): a
/// checkpoint trained on it studied in its own society and in the paper's 21 learning agents
/// (the one-vehicle policy acting for each), its character space's boxes (one per v*) giving
/// both target speeds, oracle − fce against `eftb eval` in that society, and a driving/ring
/// checkpoint (14 observation values, not 18) refused.
#[test]
fn ring_eftm_studies_both_target_speeds_and_the_papers_society() {
    let ck = train("driving/ring-eftm", "eft", "eftm", &["--steps", "150"]);
    // Two v* = 3.5 and two v* = 4.0 characters ([c1 1{v*=3.5}, c1 1{v*=4.0}, c2, c3]).
    let chars = "[[1.5, 0, 0.1, 0.1], [2.1, 0, 0.5, 0.5], [0, 1.5, 0.1, 0.1], [0, 2.1, 0.5, 0.5]]";
    let paper = [
        "--param",
        "agents=21",
        "--param",
        "idm_humans=0",
        "--param",
        "lc_humans=0",
    ];
    let run = |name: &str, extra: &[&str]| -> PathBuf {
        let out = tmp(name);
        let mut args = vec![
            "diversity",
            "--checkpoint",
            &ck,
            "--env",
            "driving/ring-eftm",
            "--characters",
            chars,
            "--placements",
            "2",
            "--steps",
            "30",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        ok(&args);
        out
    };
    for (name, extra, agents) in [("eftm-own", &[][..], 1), ("eftm-paper", &paper[..], 21)] {
        let out = run(name, extra);
        let per = Csv::read(&out.join("per_character.csv"));
        let mut want = vec!["index", "c_1", "c_2", "c_3", "c_4", "placement"];
        want.extend(MEASURES);
        want.extend(["return", "ceiling", "headroom", "return_share"]);
        assert_eq!(per.header, want, "{name}");
        assert_eq!(per.rows.len(), 4 * 2, "{name}");
        for r in 0..per.rows.len() {
            let (w35, w40) = (per.f(r, "c_1"), per.f(r, "c_2"));
            // The ceiling is the R1 weight c1 per step, whichever v* carries it.
            assert!(
                (per.f(r, "ceiling") - 30.0 * (w35 + w40)).abs() < 1e-4,
                "{name} row {r}"
            );
            assert!(per.f(r, "headroom") >= 0.0, "{name} row {r}");
            // speed_error is |v − v*| with the character's v*: its mean is at least
            // |mean speed − v*|.
            let v_star = if w35 > 0.0 { 3.5 } else { 4.0 };
            let gap = (per.f(r, "speed") - v_star).abs();
            assert!(
                per.f(r, "speed_error") >= gap - 1e-9,
                "{name} row {r}: {} < {gap}",
                per.f(r, "speed_error")
            );
        }
        let eta = Csv::read(&out.join("eta2.csv"));
        assert_eq!(eta.rows.len(), MEASURES.len() + 2, "{name}");
        let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
        let of = Csv::read(&out.join("oracle_fce.csv"));
        if agents == 1 {
            assert_eq!(of.rows.len(), 0, "{name}: one agent, no n-group society");
            assert!(
                summary.contains("n = 2: not run (driving/ring-eftm has 1 agent(s)"),
                "{summary}"
            );
            continue;
        }
        assert_eq!(of.rows.len(), 2, "{name}");
        let per_p = Csv::read(&out.join("oracle_fce_placements.csv"));
        for method in ["oracle", "fce"] {
            let e = tmp(&format!("eftm-eval-{method}.csv"));
            let mut args = vec![
                "eval",
                "--checkpoint",
                &ck,
                "--env",
                "driving/ring-eftm",
                "--method",
                method,
                "--groups",
                "2",
                "--seeds",
                "2",
                "--steps",
                "30",
                "--out",
                e.to_str().unwrap(),
            ];
            args.extend_from_slice(&paper);
            ok(&args);
            let ev = Csv::read(&e);
            for p in 0..2 {
                let row = (0..ev.rows.len())
                    .find(|&r| ev.f(r, "seed") as usize == p && ev.f(r, "agent") == 0.0)
                    .unwrap();
                assert!(
                    (ev.f(row, "return") - per_p.f(p, method)).abs() < 1e-3,
                    "{method} seed {p}"
                );
            }
        }
    }
    // corners+centre on the union of the two v* boxes: each box's 8 corners and its centre.
    let sel = tmp("eftm-corners");
    ok(&[
        "diversity",
        "--checkpoint",
        &ck,
        "--env",
        "driving/ring-eftm",
        "--placements",
        "1",
        "--steps",
        "2",
        "--out",
        sel.to_str().unwrap(),
    ]);
    let chars = Csv::read(&sel.join("characters.csv"));
    assert_eq!(chars.rows.len(), 18);
    let v35 = (0..18).filter(|&r| chars.f(r, "c_1") > 0.0).count();
    let v40 = (0..18).filter(|&r| chars.f(r, "c_2") > 0.0).count();
    assert_eq!((v35, v40), (9, 9));
    // A driving/ring checkpoint is refused, naming the field.
    refused(
        &[
            "diversity",
            "--checkpoint",
            ring_checkpoint(),
            "--env",
            "driving/ring-eftm",
            "--out",
            tmp("eftm-refused").to_str().unwrap(),
        ],
        &["--checkpoint", "scenario id"],
    );
}
