//! The method x n table of each experiment (`table.csv`): mean and 95% t interval over
//! training seeds, a Welch test against the reference with Holm's correction, the best mean per
//! n.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::Result;

use super::doc::Page;
use super::load::Data;
use super::scores::{identical_methods, main_scores};
use super::svg::{self, Pt};
use super::{f, ordered, strings};
use crate::io::write_csv_atomic;
use crate::stats;

/// One cell of a method x n table.
#[derive(Clone, Debug)]
pub struct Cell {
    /// The experiment's name.
    pub experiment: String,
    /// The method of the row.
    pub method: String,
    /// The society's diversity level n of the column.
    pub n: u64,
    /// Focal returns over the training seeds: mean, spread and 95% t interval.
    pub summary: stats::Summary,
    /// Welch's t-test against the reference at the same n; `None` for the reference, under two runs a side, or no variance.
    pub welch: Option<stats::Welch>,
    /// Holm's adjustment of `welch`'s p across the table's tests.
    pub p_holm: Option<f64>,
    /// Highest mean at this n (ties all best): bold in the table.
    pub best: bool,
}

impl Cell {
    /// Holm-adjusted p below 0.05: marked † in the table.
    pub fn significant(&self) -> bool {
        self.p_holm.is_some_and(|p| p < 0.05)
    }
}

/// The method x n table of an experiment with Welch tests against the reference and Holm's
/// correction across the table's tests.
pub fn table(data: &Data, experiment: &str) -> Vec<Cell> {
    let scores = main_scores(data, experiment);
    let reference = data.reference.get(experiment).cloned().unwrap_or_default();
    let methods = ordered(scores.iter().map(|s| s.method.clone()));
    let ns: BTreeSet<u64> = scores.iter().map(|s| s.n).collect();
    let get = |m: &str, n: u64| -> Vec<f64> {
        scores
            .iter()
            .filter(|s| s.method == m && s.n == n)
            .map(|s| s.focal)
            .collect()
    };
    let mut cells = Vec::new();
    for m in &methods {
        for &n in &ns {
            let xs = get(m, n);
            if xs.is_empty() {
                continue;
            }
            let welch = (*m != reference)
                .then(|| stats::welch_t_test(&xs, &get(&reference, n)))
                .flatten();
            cells.push(Cell {
                experiment: experiment.to_string(),
                method: m.clone(),
                n,
                summary: stats::ci95(&xs),
                welch,
                p_holm: None,
                best: false,
            });
        }
    }
    let p: Vec<Option<f64>> = cells.iter().map(|c| c.welch.map(|w| w.p)).collect();
    for (c, adj) in cells.iter_mut().zip(stats::holm_where_tested(&p)) {
        c.p_holm = adj;
    }
    for &n in &ns {
        let best = cells
            .iter()
            .filter(|c| c.n == n)
            .map(|c| c.summary.mean)
            .fold(f64::NEG_INFINITY, f64::max);
        for c in cells.iter_mut().filter(|c| c.n == n) {
            c.best = c.summary.mean == best;
        }
    }
    cells
}

/// A cell as the table shows it: `mean ± half`, † when significant, bold when best.
fn cell_text(c: &Cell) -> String {
    let mark = if c.significant() { " †" } else { "" };
    let body = format!("{}{mark}", c.summary.mean_pm(svg::fmt_num));
    if c.best {
        format!("**{body}**")
    } else {
        body
    }
}

/// `table.csv`: one row per [`Cell`], with the experiment's reference method.
pub fn write_csv(path: &Path, data: &Data, tables: &[(String, Vec<Cell>)]) -> Result<()> {
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "method",
            "n",
            "runs",
            "mean",
            "std",
            "ci95_low",
            "ci95_high",
            "reference",
            "welch_t",
            "welch_df",
            "p",
            "p_holm",
            "significant",
            "best",
        ]),
        tables.iter().flat_map(|(e, cells)| {
            let reference = data.reference.get(e).cloned().unwrap_or_default();
            cells.iter().map(move |c| {
                vec![
                    c.experiment.clone(),
                    c.method.clone(),
                    c.n.to_string(),
                    c.summary.n.to_string(),
                    f(c.summary.mean),
                    f(c.summary.std),
                    f(c.summary.low()),
                    f(c.summary.high()),
                    reference.clone(),
                    c.welch.map_or(String::new(), |w| f(w.t)),
                    c.welch.map_or(String::new(), |w| f(w.df)),
                    c.welch.map_or(String::new(), |w| f(w.p)),
                    c.p_holm.map_or(String::new(), f),
                    c.significant().to_string(),
                    c.best.to_string(),
                ]
            })
        }),
    )
}

/// The n levels of a table, ascending.
pub fn levels(cells: &[Cell]) -> Vec<u64> {
    cells
        .iter()
        .map(|c| c.n)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect()
}

/// The table section of experiment `e`: the method x n table, a note per group of methods
/// with bit-identical scores, and the bar chart.
pub fn section(page: &mut Page, data: &Data, e: &str, reference: &str, cells: &[Cell]) {
    if cells.is_empty() {
        return;
    }
    let ns = levels(cells);
    let methods = ordered(cells.iter().map(|c| c.method.clone()));
    let runs = cells.iter().map(|c| c.summary.n).max().unwrap_or(0);
    let head = std::iter::once("method".to_string())
        .chain(ns.iter().map(|n| format!("n = {n}")))
        .collect();
    let find = |m: &str, n: u64| cells.iter().find(|c| c.method == m && c.n == n);
    let rows = methods
        .iter()
        .map(|m| {
            std::iter::once(m.clone())
                .chain(
                    ns.iter()
                        .map(|n| find(m, *n).map_or("–".to_string(), cell_text)),
                )
                .collect()
        })
        .collect();
    page.text_table(
        format!(
            "Return per method and diversity level n (reference `{reference}`, up to {runs} \
             training seeds; `table.csv`):"
        ),
        head,
        rows,
    );
    for group in identical_methods(&data.scores, e) {
        page.note(format!(
            "Identical: {} returned bit-identical scores in every run (every n and training \
             seed): on this task the thinking agent's actions did not depend on what these \
             methods give it (an inferred, predicted or true character), so their comparison \
             says nothing of the methods.",
            group.join(" = ")
        ));
    }
    let series: Vec<(String, Vec<Option<Pt>>)> = methods
        .iter()
        .map(|m| {
            let pts = ns
                .iter()
                .map(|n| {
                    find(m, *n).map(|c| Pt {
                        x: *n as f64,
                        y: c.summary.mean,
                        lo: c.summary.low(),
                        hi: c.summary.high(),
                    })
                })
                .collect();
            (m.clone(), pts)
        })
        .collect();
    page.plot(svg::bar_chart(
        &format!("{e}: return per n (95% CI)"),
        "diversity level n",
        "return",
        &ns.iter().map(|n| format!("n = {n}")).collect::<Vec<_>>(),
        &series,
    ));
}
