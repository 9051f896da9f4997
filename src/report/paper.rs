//! Published numbers beside ours (`[experiment.paper]` in the suite file): per method and n, the
//! paper's return, our mean with its 95 % interval over training seeds, the difference and
//! whether the paper's number lies inside our interval (`paper.csv`, a table per experiment).

use std::path::Path;

use anyhow::Result;

use super::doc::Page;
use super::load::Data;
use super::strings;
use super::svg;
use super::tables::Cell;
use crate::io::write_csv_atomic;

/// One published number with ours beside it.
#[derive(Clone, Debug)]
pub struct Beside<'a> {
    /// The method.
    pub method: &'a str,
    /// The society's diversity level.
    pub n: u64,
    /// The published return.
    pub paper: f64,
    /// Ours at the same method and n, where the suite has it.
    pub ours: Option<&'a Cell>,
}

/// The published numbers of experiment `e`, each with our cell of the same method and n.
pub fn beside<'a>(data: &'a Data, e: &str, cells: &'a [Cell]) -> Vec<Beside<'a>> {
    data.paper
        .iter()
        .filter(|((x, _, _), _)| x == e)
        .map(|((_, m, n), &p)| Beside {
            method: m,
            n: *n,
            paper: p,
            ours: cells.iter().find(|c| &c.method == m && c.n == *n),
        })
        .collect()
}

/// The report's table: per method, `ours [interval] / paper (difference)` at every n.
pub fn section(page: &mut Page, e: &str, rows: &[Beside]) {
    if rows.is_empty() {
        return;
    }
    let mut ns: Vec<u64> = rows.iter().map(|r| r.n).collect();
    ns.sort_unstable();
    ns.dedup();
    let mut methods: Vec<&str> = Vec::new();
    for r in rows {
        if !methods.contains(&r.method) {
            methods.push(r.method);
        }
    }
    let head = std::iter::once("method".to_string())
        .chain(ns.iter().map(|n| format!("n = {n}")))
        .collect();
    let body = methods
        .iter()
        .map(|m| {
            std::iter::once(m.to_string())
                .chain(ns.iter().map(|n| {
                    rows.iter()
                        .find(|r| r.method == *m && r.n == *n)
                        .map_or("–".to_string(), text)
                }))
                .collect()
        })
        .collect();
    page.text_table(
        format!(
            "{e}: ours beside the paper's numbers (the suite's `paper` key): our mean [95 % \
             interval over training seeds] / the paper's, and ours minus the paper's; `*` where \
             the paper's number lies outside our interval (`paper.csv`):"
        ),
        head,
        body,
    );
}

fn text(r: &Beside) -> String {
    let p = svg::fmt_num(r.paper);
    match r.ours {
        None => format!("– / {p}"),
        Some(c) => {
            let s = &c.summary;
            let outside = if inside(r) == Some(false) { " *" } else { "" };
            format!(
                "{} / {p} ({}{}){outside}",
                s.mean_pm(svg::fmt_num),
                if s.mean >= r.paper { "+" } else { "" },
                svg::fmt_num(s.mean - r.paper)
            )
        }
    }
}

/// Whether the paper's number lies inside our 95 % interval (`None`: no interval).
fn inside(r: &Beside) -> Option<bool> {
    let s = &r.ours?.summary;
    let (lo, hi) = (s.low(), s.high());
    (lo.is_finite() && hi.is_finite()).then_some(lo <= r.paper && r.paper <= hi)
}

/// `paper.csv`: one row per published number, where any experiment has them; a file left by an
/// earlier report of the folder is removed when none has.
pub fn write_csv(path: &Path, rows: &[(String, Vec<Beside>)]) -> Result<()> {
    if rows.iter().all(|(_, r)| r.is_empty()) {
        if path.is_file() {
            std::fs::remove_file(path)?;
        }
        return Ok(());
    }
    let num = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "method",
            "n",
            "paper",
            "seeds",
            "mean",
            "low",
            "high",
            "diff",
            "paper_inside",
        ]),
        rows.iter().flat_map(|(e, rs)| {
            rs.iter().map(move |r| {
                let s = r.ours.map(|c| &c.summary);
                vec![
                    e.clone(),
                    r.method.to_string(),
                    r.n.to_string(),
                    r.paper.to_string(),
                    s.map_or("0".to_string(), |s| s.n.to_string()),
                    num(s.map(|s| s.mean)),
                    num(s.map(|s| s.low())),
                    num(s.map(|s| s.high())),
                    num(s.map(|s| s.mean - r.paper)),
                    inside(r).map_or(String::new(), |b| b.to_string()),
                ]
            })
        }),
    )
}
