//! The character-diversity runs of a suite (`[experiment.diversity]`, `eftb diversity`): their
//! headline figures per training seed (`diversity.csv`).

use std::path::Path;

use anyhow::Result;

use super::doc::Page;
use super::load::{col, num, num_or_nan, read_csv};
use super::{f, strings};
use crate::io::write_csv_atomic;
use crate::suite::plan::Run;

/// One `eftb diversity` run's headline figures (`[experiment.diversity]`).
#[derive(Clone, Debug)]
pub struct DiversityRow {
    pub experiment: String,
    pub seed: u64,
    pub run: String,
    /// `(quantity, eta^2)` in `eta2.csv`'s order (`NaN` where the quantity is constant).
    pub eta2: Vec<(String, f64)>,
    /// The swap-regret rows whose own character is best by more than the interval, of those
    /// with a verdict.
    pub own_best: (usize, usize),
    /// Mean headroom over the mean ceiling, over the characters (`None` without a ceiling).
    pub headroom_share: Option<f64>,
    /// `(n, oracle − fce mean)`.
    pub oracle_fce: Vec<(u64, f64)>,
}

/// The headline figures of a finished `eftb diversity` run in `rd`.
pub(super) fn load_run(rd: &Path, run: &Run) -> Result<DiversityRow> {
    let p = rd.join("eta2.csv");
    let (h, rows) = read_csv(&p)?;
    let (cq, ce) = (col(&h, "quantity", &p)?, col(&h, "eta2", &p)?);
    let eta2 = rows
        .iter()
        .map(|r| Ok((r[cq].clone(), num_or_nan(&r[ce], &p)?)))
        .collect::<Result<_>>()?;
    let p = rd.join("swap_regret.csv");
    let (h, rows) = read_csv(&p)?;
    let co = col(&h, "own_best", &p)?;
    let verdicts: Vec<&str> = rows
        .iter()
        .map(|r| r[co].as_str())
        .filter(|v| !v.is_empty())
        .collect();
    let own_best = (
        verdicts.iter().filter(|v| **v == "true").count(),
        verdicts.len(),
    );
    let p = rd.join("headroom.csv");
    let (h, rows) = read_csv(&p)?;
    let (chm, ccm) = (col(&h, "headroom_mean", &p)?, col(&h, "ceiling_mean", &p)?);
    let mut sums = Some((0.0, 0.0));
    for r in &rows {
        let (hm, cm) = (num_or_nan(&r[chm], &p)?, num_or_nan(&r[ccm], &p)?);
        sums = sums
            .filter(|_| hm.is_finite() && cm.is_finite())
            .map(|(a, b)| (a + hm, b + cm));
    }
    let headroom_share = sums.filter(|_| !rows.is_empty()).map(|(a, b)| a / b);
    let p = rd.join("oracle_fce.csv");
    let oracle_fce = if p.is_file() {
        let (h, rows) = read_csv(&p)?;
        let (cn, cd) = (col(&h, "n", &p)?, col(&h, "diff_mean", &p)?);
        rows.iter()
            .map(|r| Ok((num(&r[cn], &p)? as u64, num_or_nan(&r[cd], &p)?)))
            .collect::<Result<_>>()?
    } else {
        Vec::new()
    };
    Ok(DiversityRow {
        experiment: run.experiment.clone(),
        seed: run.seed,
        run: run.id.clone(),
        eta2,
        own_best,
        headroom_share,
        oracle_fce,
    })
}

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
