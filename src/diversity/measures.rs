//! The figures of a diversity run, computed from its [`Outcome`]: eta^2 of every measure and
//! of the return ([`Outcome::eta2`]), the swap-regret rows ([`Outcome::swap_rows`]), the
//! headroom ([`Outcome::headroom`]) and the headline figures ([`Outcome::headline`]).

use super::Outcome;
use crate::stats;

/// eta^2 and the ANOVA of one quantity over characters x placements.
#[derive(Clone, Debug, PartialEq)]
pub struct Eta2Row {
    /// A measure's name, or `return`.
    pub quantity: String,
    /// The one-way ANOVA over the characters (groups) and placements (samples): eta^2, F and p.
    pub anova: stats::Anova,
}

/// One swap-regret row: true character `index`, its own-character return against the best
/// other fed character's.
#[derive(Clone, Debug, PartialEq)]
pub struct SwapRow {
    /// The true character's index in the studied characters.
    pub index: usize,
    /// Mean return fed each character (the row of the matrix).
    pub means: Vec<f64>,
    /// The fed character (other than the true one) with the highest mean return.
    pub best_other: Option<usize>,
    /// Paired differences own − best other over the placements.
    pub margin: Option<stats::Summary>,
}

impl SwapRow {
    /// Whether the own character is the row's best by more than the interval: the 95 % paired
    /// t-interval of own − best other lies above 0.
    pub fn own_best(&self) -> Option<bool> {
        self.margin.map(|s| s.low() > 0.0)
    }
}

/// The headline figures, beside what the issue expects of a task where characters matter.
#[derive(Clone, Debug, PartialEq)]
pub struct Headline {
    /// eta^2 of the mean speed (backends with a `speed` measure).
    pub eta2_speed: Option<f64>,
    /// eta^2 of the return.
    pub eta2_return: f64,
    /// The share of swap-regret rows whose own character is best by more than the interval.
    pub own_best_share: Option<f64>,
    /// Mean headroom over the mean ceiling, over characters and placements.
    pub headroom_share: Option<f64>,
    /// The largest change of the mean return under the true character from feeding another,
    /// relative to the own-character return.
    pub max_swap_change: f64,
    /// The largest swap regret: own-character mean return minus fed-another's, over the rows
    /// (`NaN` with one character; negative where feeding any other character helps).
    pub max_regret: f64,
}

impl Outcome {
    /// eta^2 of every measure, then of the return.
    pub fn eta2(&self) -> Vec<Eta2Row> {
        let mut out: Vec<Eta2Row> = self
            .measure_names
            .iter()
            .enumerate()
            .map(|(j, name)| {
                let groups: Vec<Vec<f64>> = self
                    .measures
                    .iter()
                    .map(|rows| rows.iter().filter_map(|r| r.get(j).copied()).collect())
                    .collect();
                Eta2Row {
                    quantity: name.clone(),
                    anova: stats::one_way_anova(&groups),
                }
            })
            .collect();
        let returns: Vec<Vec<f64>> = (0..self.characters.len())
            .map(|c| self.swap[c][c].clone())
            .collect();
        out.push(Eta2Row {
            quantity: "return".into(),
            anova: stats::one_way_anova(&returns),
        });
        // The return as a share of the ceiling: the character's reward weights scale the return
        // (eta^2 of the return is near 1 whenever they differ); this share is what is left.
        let shares: Option<Vec<Vec<f64>>> = (0..self.characters.len())
            .map(|c| {
                self.ceilings[c]
                    .iter()
                    .zip(&self.swap[c][c])
                    .map(|(ceil, r)| ceil.filter(|x| *x > 0.0).map(|x| r / x))
                    .collect()
            })
            .collect();
        if let Some(shares) = shares {
            out.push(Eta2Row {
                quantity: "return_share".into(),
                anova: stats::one_way_anova(&shares),
            });
        }
        out
    }

    /// The swap-regret rows.
    pub fn swap_rows(&self) -> Vec<SwapRow> {
        let m = self.characters.len();
        (0..m)
            .map(|t| {
                let means: Vec<f64> = self.swap[t].iter().map(|xs| stats::mean(xs)).collect();
                let best_other = (0..m)
                    .filter(|&f| f != t)
                    .max_by(|&a, &b| means[a].total_cmp(&means[b]));
                let margin = best_other.map(|b| {
                    let d: Vec<f64> = self.swap[t][t]
                        .iter()
                        .zip(&self.swap[t][b])
                        .map(|(own, other)| own - other)
                        .collect();
                    stats::ci95(&d)
                });
                SwapRow {
                    index: t,
                    means,
                    best_other,
                    margin,
                }
            })
            .collect()
    }

    /// Per character: headroom (ceiling − return) over the placements, where there is a ceiling.
    pub fn headroom(&self, c: usize) -> Option<(stats::Summary, f64)> {
        let ceil: Option<Vec<f64>> = self.ceilings[c].iter().copied().collect();
        let ceil = ceil?;
        let h: Vec<f64> = ceil
            .iter()
            .zip(&self.swap[c][c])
            .map(|(c, r)| c - r)
            .collect();
        // The ceiling bounds the return: headroom is at least 0.
        Some((
            stats::t_interval_within(&h, 0.95, 0.0, f64::INFINITY),
            stats::mean(&ceil),
        ))
    }

    /// The headline figures.
    pub fn headline(&self) -> Headline {
        let eta = self.eta2();
        let eta2_speed = eta
            .iter()
            .find(|r| r.quantity == "speed")
            .map(|r| r.anova.eta2);
        let eta2_return = eta
            .iter()
            .find(|r| r.quantity == "return")
            .map_or(f64::NAN, |r| r.anova.eta2);
        let rows = self.swap_rows();
        let verdicts: Vec<bool> = rows.iter().filter_map(SwapRow::own_best).collect();
        let own_best_share = (!verdicts.is_empty())
            .then(|| verdicts.iter().filter(|v| **v).count() as f64 / verdicts.len() as f64);
        let hs: Option<Vec<(stats::Summary, f64)>> = (0..self.characters.len())
            .map(|c| self.headroom(c))
            .collect();
        let headroom_share = hs.filter(|v| !v.is_empty()).map(|v| {
            let h: f64 = v.iter().map(|(s, _)| s.mean).sum();
            let c: f64 = v.iter().map(|(_, c)| c).sum();
            h / c
        });
        let max_swap_change = rows
            .iter()
            .flat_map(|r| {
                let own = r.means[r.index];
                r.means.iter().map(move |x| ((x - own) / own).abs())
            })
            .filter(|x| x.is_finite())
            .fold(0.0, f64::max);
        let max_regret = rows
            .iter()
            .flat_map(|r| {
                let own = r.means[r.index];
                r.means
                    .iter()
                    .enumerate()
                    .filter(move |(f, _)| *f != r.index)
                    .map(move |(_, x)| own - x)
            })
            .fold(f64::NAN, f64::max);
        Headline {
            max_regret,
            eta2_speed,
            eta2_return,
            own_best_share,
            headroom_share,
            max_swap_change,
        }
    }
}
