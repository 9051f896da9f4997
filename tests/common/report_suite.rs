//! A small finished suite and its report, made once per test binary, for the tests that
//! recompute the report's numbers from the runs' own CSVs (`tests/report_outputs.rs`,
//! `tests/stats_python.rs`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// toy/line with three training seeds (the seed is the unit of the paired tests), two learners
/// (two learning curves), every EFT method at two n and two noise levels, and inference of two
/// characters at two T and two noise levels in a recorded box (chance baselines); every
/// training run evaluates its policy every 12 episodes and at the end (`train_eval.csv`);
/// two methods have published numbers beside them (`[experiment.paper]`, `paper.csv`).
pub const SUITE: &str = r#"
name = "report-outputs"

[[experiment]]
name = "line"
env = "toy/line"
seeds = [0, 1, 2]
learners = ["eft", "td3"]
methods = ["proposed", "fce", "without", "oracle"]
groups = [1, 2]

[experiment.paper]
proposed = [1.5, -2.0]
td3 = [0.25, 0.5]

[experiment.train]
episodes = 30
steps = 10
space = { kind = "box", low = [0.0, 0.0], high = [1.0, 2.0] }
eval_every = 12
eval_episodes = 3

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
seeds = 3
steps = 10
observe_steps = 10
iterations = 5
noise = [0.0, 0.1]

[experiment.infer]
characters = [[0.5, 0.2], [0.9, 1.5]]
steps = [10, 20]
iterations = 40
noise = [0.0, 0.2]
"#;

/// The suite folder (run once per test binary) and its report folder.
pub fn folder() -> &'static (PathBuf, PathBuf) {
    static DIR: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = super::tmp("report-outputs", "suite");
        let _ = std::fs::remove_dir_all(&dir);
        let s = eftb::suite::Suite::parse(Path::new("report.toml"), SUITE).expect("suite parses");
        let opts = eftb::suite::Options {
            jobs: 2,
            shard: None,
            dry_run: false,
            force: false,
            quiet: true,
        };
        let o = eftb::suite::run_suite(&s, &dir, &opts).expect("suite runs");
        assert_eq!(o.failed, 0);
        let rep = eftb::report::build_with(&dir, &dir.join("report"), true).expect("report");
        (dir, rep)
    })
}

/// The rows of a CSV file, each a map from column to cell.
pub fn rows(p: &Path) -> Vec<BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let head: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            head.iter()
                .cloned()
                .zip(rec.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}

/// Each finished run of the folder: its id, its `run.json` job (as JSON) and its folder.
pub fn runs(dir: &Path) -> Vec<(String, serde_json::Value, PathBuf)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir.join("runs")).unwrap().flatten() {
        let id = e.file_name().to_string_lossy().into_owned();
        if id.starts_with('.') {
            continue;
        }
        let text = std::fs::read_to_string(e.path().join("run.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        out.push((id, v["run"].clone(), e.path()));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}
