//! The report's episode (issue 30, item 2): a suite on an environment that draws itself gets,
//! per experiment, an animation of the best method at the largest n, written beside the report
//! and inlined in the HTML, whose panel's returns are the evaluation's own (seed 0 of the run's
//! `eval.csv`); the same folder gives the same picture; a folder whose checkpoint is gone still
//! gets its report, with a note saying why no episode is drawn.

mod common;

use std::path::Path;

const SUITE: &str = r#"
name = "report-episode"

[[experiment]]
name = "adv"
env = "mpe/simple_adversary"
seeds = [4, 2]
learners = ["eft"]
methods = ["oracle", "fce"]
groups = [1, 2]

[experiment.train]
episodes = 2
steps = 10

[experiment.eval]
seeds = 2
steps = 25
"#;

/// `(thinker return, mean return of all)` of `eval.csv`'s seed-0 rows, as the panel prints them.
fn seed0_returns(eval_csv: &Path) -> (String, String) {
    let text = std::fs::read_to_string(eval_csv).unwrap();
    let rows: Vec<Vec<String>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .filter(|r: &Vec<String>| r[0] == "0")
        .collect();
    let ret = |r: &Vec<String>| r[4].parse::<f64>().unwrap();
    let all = rows.iter().map(ret).sum::<f64>() / rows.len() as f64;
    let thinker = rows.iter().find(|r| r[3] != "policy").map(ret).unwrap();
    (format!("{thinker:.2}"), format!("{all:.2}"))
}

#[test]
fn the_report_draws_the_best_methods_episode_at_the_largest_n() {
    let dir = common::tmp("report-episode", "suite");
    let _ = std::fs::remove_dir_all(&dir);
    let s = eftb::suite::Suite::parse(Path::new("episode.toml"), SUITE).unwrap();
    let opts = eftb::suite::Options {
        jobs: 2,
        shard: None,
        dry_run: false,
        force: false,
        quiet: true,
    };
    assert_eq!(eftb::suite::run_suite(&s, &dir, &opts).unwrap().failed, 0);
    let rep = eftb::report::build(&dir, &dir.join("report")).unwrap();
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    let html = std::fs::read_to_string(rep.join("report.html")).unwrap();
    // The best method at n = 2 by table.csv (the first of a tie, in the table's order), and its
    // run with the lowest training seed.
    let table = common::report_suite::rows(&rep.join("table.csv"));
    let at2: Vec<_> = table.iter().filter(|r| r["n"] == "2").collect();
    let best = at2.iter().find(|r| r["best"] == "true").unwrap();
    let run = format!("adv.eval.{}.n2.s2", best["method"]);
    let line = md
        .lines()
        .find(|l| l.starts_with("Episode: "))
        .unwrap_or_else(|| panic!("no episode in {md}"));
    assert!(line.contains(&format!("`{run}`")), "{line}\n{at2:?}");
    assert!(line.contains("26 frames, one every 1 steps"), "{line}");
    let (thinker, all) = seed0_returns(&dir.join("runs").join(&run).join("eval.csv"));
    assert!(
        line.contains(&format!("return of the thinker(s): {thinker}"))
            && line.contains(&format!("mean return of all 3 agents: {all}")),
        "the panel's returns are not eval.csv's seed 0 ({thinker}, {all}): {line}"
    );
    let anim = std::fs::read_to_string(rep.join("episode_adv.svg")).unwrap();
    assert_eq!(anim.matches("<animate ").count(), 26);
    assert!(
        html.contains("<figure><svg") && html.contains(&anim[anim.find("<g").unwrap()..][..200])
    );
    // The page with its animation loads in Chromium without a console message.
    if let Some((console, dom)) = common::browser::open(&rep.join("report.html")) {
        assert!(console.is_empty(), "{}", console.join("\n"));
        assert!(dom.contains("<figure><svg"));
    }
    // Deterministic: the same folder, the same picture.
    let again = eftb::report::build(&dir, &dir.join("report2")).unwrap();
    assert_eq!(
        std::fs::read(again.join("episode_adv.svg")).unwrap(),
        anim.as_bytes()
    );
    // Without the checkpoint the report is still written, and says why there is no episode.
    let policy_run = dir.join("runs").join("adv.train.eft.s2");
    std::fs::remove_file(policy_run.join("checkpoint.json")).unwrap();
    let rep3 = eftb::report::build(&dir, &dir.join("report3")).unwrap();
    let md3 = std::fs::read_to_string(rep3.join("report.md")).unwrap();
    assert!(md3.contains("No episode drawn for adv:"), "{md3}");
    assert!(md3.contains("checkpoint.json"), "{md3}");
    assert!(!rep3.join("episode_adv.svg").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
