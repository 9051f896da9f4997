//! The CSV tables of a diversity run ([`Outcome::write`]): `characters.csv`,
//! `per_character.csv`, `eta2.csv`, `swap_regret.csv`, `swap_regret_cells.csv`,
//! `headroom.csv`, `oracle_fce.csv` and `oracle_fce_placements.csv`, then `summary.md`.

use std::path::Path;

use anyhow::Result;

use super::Outcome;
use crate::io::{write_atomic, write_csv_atomic};
use crate::stats;

/// A header row from its column names.
fn h(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

impl Outcome {
    /// The character columns' names: `c_1`, `c_2`, ...
    fn char_header(&self) -> Vec<String> {
        (1..=self.components.len())
            .map(|k| format!("c_{k}"))
            .collect()
    }

    /// The components of character `c`, one cell each.
    fn char_cells(&self, c: usize) -> Vec<String> {
        self.characters[c].iter().map(|v| v.to_string()).collect()
    }

    /// Write every table and `summary.md` into `dir`, each file atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        self.write_characters(dir)?;
        self.write_per_character(dir)?;
        self.write_eta2(dir)?;
        self.write_swap_regret(dir)?;
        self.write_headroom(dir)?;
        self.write_oracle_fce(dir)?;
        let md = self.summary_markdown();
        write_atomic(&dir.join("summary.md"), |w| Ok(w.write_all(md.as_bytes())?))
    }

    /// `characters.csv`: the characters studied, by index.
    fn write_characters(&self, dir: &Path) -> Result<()> {
        let m = self.characters.len();
        let mut header = h(&["index"]);
        header.extend(self.char_header());
        write_csv_atomic(
            &dir.join("characters.csv"),
            &header,
            (0..m).map(|c| {
                let mut r = vec![c.to_string()];
                r.extend(self.char_cells(c));
                r
            }),
        )
    }

    /// `per_character.csv`: one row per character and placement (the diagonal of the swap
    /// matrix): measures, return, ceiling, headroom and the return's share of the ceiling.
    fn write_per_character(&self, dir: &Path) -> Result<()> {
        let m = self.characters.len();
        let mut header = h(&["index"]);
        header.extend(self.char_header());
        header.push("placement".into());
        header.extend(self.measure_names.iter().cloned());
        header.extend(h(&["return", "ceiling", "headroom", "return_share"]));
        let mut rows = Vec::new();
        for c in 0..m {
            for p in 0..self.placements {
                let mut r = vec![c.to_string()];
                r.extend(self.char_cells(c));
                r.push(p.to_string());
                let ms = &self.measures[c][p];
                r.extend((0..self.measure_names.len()).map(|j| opt(ms.get(j).copied())));
                let ret = self.swap[c][c][p];
                let ceil = self.ceilings[c][p];
                r.push(ret.to_string());
                r.push(opt(ceil));
                r.push(opt(ceil.map(|x| x - ret)));
                r.push(opt(ceil.filter(|x| *x > 0.0).map(|x| ret / x)));
                rows.push(r);
            }
        }
        write_csv_atomic(&dir.join("per_character.csv"), &header, rows)
    }

    /// `eta2.csv`: eta^2 and the one-way ANOVA of every quantity ([`Outcome::eta2`]).
    fn write_eta2(&self, dir: &Path) -> Result<()> {
        let m = self.characters.len();
        let eta = self.eta2();
        write_csv_atomic(
            &dir.join("eta2.csv"),
            &h(&[
                "quantity",
                "eta2",
                "f",
                "df_between",
                "df_within",
                "p",
                "characters",
                "placements",
            ]),
            eta.iter().map(|e| {
                vec![
                    e.quantity.clone(),
                    num(e.anova.eta2),
                    num(e.anova.f),
                    e.anova.df_between.to_string(),
                    e.anova.df_within.to_string(),
                    num(e.anova.p),
                    m.to_string(),
                    self.placements.to_string(),
                ]
            }),
        )
    }

    /// `swap_regret.csv` (the matrix, with each row's margin over the best other fed
    /// character) and `swap_regret_cells.csv` (every cell with its interval and regret).
    fn write_swap_regret(&self, dir: &Path) -> Result<()> {
        let m = self.characters.len();
        let rows = self.swap_rows();
        let mut header = h(&["true_index"]);
        header.extend((0..m).map(|f| format!("fed_{f}")));
        header.extend(h(&[
            "best_other",
            "margin",
            "margin_ci95_low",
            "margin_ci95_high",
            "own_best",
        ]));
        write_csv_atomic(
            &dir.join("swap_regret.csv"),
            &header,
            rows.iter().map(|r| {
                let mut v = vec![r.index.to_string()];
                v.extend(r.means.iter().map(|x| x.to_string()));
                v.push(r.best_other.map_or(String::new(), |b| b.to_string()));
                v.push(opt(r.margin.map(|s| s.mean)));
                v.push(opt(r.margin.map(|s| s.low())));
                v.push(opt(r.margin.map(|s| s.high())));
                v.push(r.own_best().map_or(String::new(), |b| b.to_string()));
                v
            }),
        )?;
        let mut cells = Vec::new();
        for (t, row) in rows.iter().enumerate() {
            for f in 0..m {
                let s = stats::ci95(&self.swap[t][f]);
                let own = row.means[t];
                cells.push(vec![
                    t.to_string(),
                    f.to_string(),
                    self.placements.to_string(),
                    s.mean.to_string(),
                    num(s.low()),
                    num(s.high()),
                    (own - s.mean).to_string(),
                ]);
            }
        }
        write_csv_atomic(
            &dir.join("swap_regret_cells.csv"),
            &h(&[
                "true_index",
                "fed_index",
                "placements",
                "mean",
                "ci95_low",
                "ci95_high",
                "regret",
            ]),
            cells,
        )
    }

    /// `headroom.csv`: per character, the mean return, ceiling and headroom with its interval
    /// ([`Outcome::headroom`]); empty cells without a ceiling.
    fn write_headroom(&self, dir: &Path) -> Result<()> {
        let m = self.characters.len();
        let mut header = h(&["index"]);
        header.extend(self.char_header());
        header.extend(h(&[
            "placements",
            "return_mean",
            "ceiling_mean",
            "headroom_mean",
            "headroom_ci95_low",
            "headroom_ci95_high",
            "headroom_pct",
        ]));
        write_csv_atomic(
            &dir.join("headroom.csv"),
            &header,
            (0..m).map(|c| {
                let mut r = vec![c.to_string()];
                r.extend(self.char_cells(c));
                r.push(self.placements.to_string());
                r.push(stats::mean(&self.swap[c][c]).to_string());
                match self.headroom(c) {
                    Some((s, ceil)) => r.extend([
                        ceil.to_string(),
                        s.mean.to_string(),
                        num(s.low()),
                        num(s.high()),
                        (100.0 * s.mean / ceil).to_string(),
                    ]),
                    None => r.extend(vec![String::new(); 5]),
                }
                r
            }),
        )
    }

    /// `oracle_fce.csv` (per `n`: the means, the paired difference with its interval and the
    /// paired t-test's `p`) and `oracle_fce_placements.csv` (every placement's pair).
    fn write_oracle_fce(&self, dir: &Path) -> Result<()> {
        let mut sum = Vec::new();
        let mut per = Vec::new();
        for o in &self.oracle_fce {
            let d: Vec<f64> = o.oracle.iter().zip(&o.fce).map(|(a, b)| a - b).collect();
            let s = stats::ci95(&d);
            let t = stats::paired_t_test(&o.oracle, &o.fce);
            sum.push(vec![
                o.groups.to_string(),
                o.oracle.len().to_string(),
                stats::mean(&o.oracle).to_string(),
                stats::mean(&o.fce).to_string(),
                s.mean.to_string(),
                num(s.low()),
                num(s.high()),
                opt(t.map(|t| t.p)),
            ]);
            for (p, (a, b)) in o.oracle.iter().zip(&o.fce).enumerate() {
                per.push(vec![
                    o.groups.to_string(),
                    p.to_string(),
                    a.to_string(),
                    b.to_string(),
                    (a - b).to_string(),
                ]);
            }
        }
        write_csv_atomic(
            &dir.join("oracle_fce.csv"),
            &h(&[
                "n",
                "placements",
                "oracle_mean",
                "fce_mean",
                "diff_mean",
                "diff_ci95_low",
                "diff_ci95_high",
                "p",
            ]),
            sum,
        )?;
        write_csv_atomic(
            &dir.join("oracle_fce_placements.csv"),
            &h(&["n", "placement", "oracle", "fce", "diff"]),
            per,
        )
    }
}

/// A number for a CSV cell: empty when `NaN`.
fn num(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        x.to_string()
    }
}

/// An optional number for a CSV cell: empty when absent or `NaN`.
fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), num)
}
