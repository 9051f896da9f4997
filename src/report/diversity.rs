//! The character-diversity runs of a suite (`[experiment.diversity]`, `eftb diversity`): their
//! headline figures per training seed (`diversity.csv`; read by [`load`](mod@super::load)).

use std::path::Path;

use anyhow::Result;

use super::doc::Page;
use super::load::DiversityRow;
use super::{f, strings};
use crate::io::write_csv_atomic;

/// `diversity.csv`: one row per (diversity run, quantity of `eta2.csv`).
pub fn write_csv(path: &Path, rows: &[DiversityRow]) -> Result<()> {
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "seed",
            "quantity",
            "eta2",
            "own_best_rows",
            "verdict_rows",
            "headroom_share",
            "run",
        ]),
        rows.iter().flat_map(|d| {
            d.eta2.iter().map(move |(q, v)| {
                vec![
                    d.experiment.clone(),
                    d.seed.to_string(),
                    q.clone(),
                    if v.is_nan() { String::new() } else { f(*v) },
                    d.own_best.0.to_string(),
                    d.own_best.1.to_string(),
                    d.headroom_share.map_or(String::new(), f),
                    d.run.clone(),
                ]
            })
        }),
    )
}

/// The diversity section of an experiment (one row per training seed); nothing without rows.
pub fn section(page: &mut Page, rows: &[&DiversityRow]) {
    use crate::diversity::{EXPECT_ETA2_SPEED, EXPECT_HEADROOM, EXPECT_OWN_BEST};
    if rows.is_empty() {
        return;
    }
    let eta = |d: &DiversityRow, q: &str| -> String {
        d.eta2
            .iter()
            .find(|(n, _)| n == q)
            .map_or("–".into(), |(_, v)| {
                if v.is_nan() {
                    "–".into()
                } else {
                    format!("{v:.3}")
                }
            })
    };
    let intro = format!(
        "Character diversity (`eftb diversity`, `diversity.csv`; a task where characters matter: \
         eta² of mean speed >= {EXPECT_ETA2_SPEED}, own character best in >= {:.0} % of the \
         swap-regret rows, headroom >= {:.0} % of the ceiling; a character-blind policy has \
         eta² 0 and swap regret 0; the reward weights scale the return, so its eta² is near 1 \
         whenever they differ, and eta² of return / ceiling is what is left):",
        100.0 * EXPECT_OWN_BEST,
        100.0 * EXPECT_HEADROOM
    );
    let head = strings(&[
        "training seed",
        "eta² speed",
        "eta² return",
        "eta² return / ceiling",
        "own best (swap regret)",
        "headroom %",
        "oracle − fce",
    ]);
    let rows = rows
        .iter()
        .map(|d| {
            let of: Vec<String> = d
                .oracle_fce
                .iter()
                .map(|(n, v)| format!("n = {n}: {}", f(*v)))
                .collect();
            vec![
                d.seed.to_string(),
                eta(d, "speed"),
                eta(d, "return"),
                eta(d, "return_share"),
                format!("{}/{}", d.own_best.0, d.own_best.1),
                d.headroom_share
                    .map_or("–".into(), |h| format!("{:.2}", 100.0 * h)),
                of.join(", "),
            ]
        })
        .collect();
    page.text_table(intro, head, rows);
}
