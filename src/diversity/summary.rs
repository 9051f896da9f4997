//! `summary.md` of a diversity run ([`Outcome::summary_markdown`]): the headline figures
//! beside what a character-blind policy and a task where characters matter give, eta^2, the
//! per-character means and oracle − fce.

use std::fmt::Write as _;

use super::{Outcome, EXPECT_ETA2_SPEED, EXPECT_HEADROOM, EXPECT_OWN_BEST};
use crate::stats;

impl Outcome {
    /// The Markdown summary (`summary.md`).
    pub fn summary_markdown(&self) -> String {
        let mut s = String::new();
        self.summary_headline(&mut s);
        self.summary_eta2(&mut s);
        self.summary_per_character(&mut s);
        self.summary_oracle_fce(&mut s);
        s
    }

    /// The title, what was run, and the table of headline figures ([`Outcome::headline`]).
    fn summary_headline(&self, s: &mut String) {
        let hl = self.headline();
        let m = self.characters.len();
        let _ = writeln!(s, "# Character diversity on `{}`\n", self.env);
        let _ = writeln!(
            s,
            "{m} characters x {} placements x {} steps, seed {}. Agent 0 has the character \
             under study; every other agent a character drawn from the space per placement (the \
             same for every character). Files: `per_character.csv`, `eta2.csv`, \
             `swap_regret.csv`, `swap_regret_cells.csv`, `headroom.csv`, `oracle_fce.csv`.\n",
            self.placements, self.steps, self.seed
        );
        let _ = writeln!(
            s,
            "| figure | value | a character-blind policy | a task where characters matter |"
        );
        let _ = writeln!(s, "|---|---|---|---|");
        let pct = |x: f64| format!("{:.1} %", 100.0 * x);
        let _ = writeln!(
            s,
            "| eta² of mean speed | {} | 0 | >= {EXPECT_ETA2_SPEED} |",
            hl.eta2_speed
                .map_or("unavailable (no behaviour measures)".into(), |x| format!(
                    "{x:.3}"
                ))
        );
        let _ = writeln!(
            s,
            "| own character best in swap-regret rows (by more than the 95 % interval) | {} | 0 % | >= {} |",
            hl.own_best_share.map_or("n/a (one character)".into(), pct),
            pct(EXPECT_OWN_BEST)
        );
        let _ = writeln!(
            s,
            "| largest swap regret (own − fed, mean over placements) | {} | 0 | |",
            fmt3(hl.max_regret)
        );
        let _ = writeln!(
            s,
            "| largest change of the return from feeding another character | {} | 0 % | |",
            pct(hl.max_swap_change)
        );
        let _ = writeln!(
            s,
            "| headroom (ceiling − return) / ceiling | {} | | >= {} |",
            hl.headroom_share
                .map_or("unavailable (no reward ceiling)".into(), pct),
            pct(EXPECT_HEADROOM)
        );
        let _ = writeln!(
            s,
            "| eta² of return (the reward weights scale it) | {} | | |",
            fmt3(hl.eta2_return)
        );
        if let Some(e) = self.eta2().iter().find(|e| e.quantity == "return_share") {
            let _ = writeln!(
                s,
                "| eta² of return / ceiling | {} | | |",
                fmt3(e.anova.eta2)
            );
        }
        s.push('\n');
        if self.measure_names.is_empty() {
            let _ = writeln!(
                s,
                "Behaviour measures are unavailable: `{}` offers no `behaviour` capability \
                 (return-based figures only).\n",
                self.env
            );
        }
    }

    /// The eta^2 section: every quantity's eta^2 with its ANOVA `F` and `p`.
    fn summary_eta2(&self, s: &mut String) {
        let _ = writeln!(s, "## eta² (between-character share of variance)\n");
        let _ = writeln!(s, "| quantity | eta² | F | p |");
        let _ = writeln!(s, "|---|---|---|---|");
        for e in self.eta2() {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                e.quantity,
                fmt3(e.anova.eta2),
                fmt3(e.anova.f),
                fmt3(e.anova.p)
            );
        }
    }

    /// The per-character section: each measure's, the return's and the headroom's means over
    /// the placements.
    fn summary_per_character(&self, s: &mut String) {
        let m = self.characters.len();
        let _ = writeln!(s, "\n## Per character (means over placements)\n");
        let mut head = String::from("| # | character |");
        let mut rule = String::from("|---|---|");
        for n in &self.measure_names {
            let _ = write!(head, " {n} |");
            rule.push_str("---|");
        }
        head.push_str(" return | headroom % |");
        rule.push_str("---|---|");
        let _ = writeln!(s, "{head}\n{rule}");
        for c in 0..m {
            let _ = write!(s, "| {c} | {:?} |", self.characters[c]);
            for j in 0..self.measure_names.len() {
                let xs: Vec<f64> = self.measures[c]
                    .iter()
                    .filter_map(|r| r.get(j).copied())
                    .collect();
                let _ = write!(s, " {:.4} |", stats::mean(&xs));
            }
            let hr = self.headroom(c).map_or(String::new(), |(h, ceil)| {
                format!("{:.2}", 100.0 * h.mean / ceil)
            });
            let _ = writeln!(s, " {:.2} | {hr} |", stats::mean(&self.swap[c][c]));
        }
    }

    /// The oracle − fce section: per `n`, the means and the difference with its interval, then
    /// the societies not run.
    fn summary_oracle_fce(&self, s: &mut String) {
        let _ = writeln!(s, "\n## oracle − fce (agent 0 thinking ahead, exact D)\n");
        if self.oracle_fce.is_empty() && self.skipped.is_empty() {
            let _ = writeln!(s, "Not run.");
        }
        for o in &self.oracle_fce {
            let d: Vec<f64> = o.oracle.iter().zip(&o.fce).map(|(a, b)| a - b).collect();
            let _ = writeln!(
                s,
                "- n = {}: oracle {:.2}, fce {:.2}, oracle − fce {}",
                o.groups,
                stats::mean(&o.oracle),
                stats::mean(&o.fce),
                stats::ci95(&d).mean_pm(|v| format!("{v:.3}"))
            );
        }
        for (n, why) in &self.skipped {
            let _ = writeln!(s, "- n = {n}: not run ({why})");
        }
    }
}

/// A number for the summary, to three decimals: `—` when `NaN`.
fn fmt3(x: f64) -> String {
    if x.is_nan() {
        "—".into()
    } else {
        format!("{x:.3}")
    }
}
