//! Performance profiles (`profiles.csv`): per method, the fraction of its runs whose return is
//! above each threshold tau, on a grid of 41 values shared by the experiment's methods.

use std::path::Path;

use anyhow::Result;

use super::aggregate::matrix;
use super::doc::Page;
use super::load::Data;
use super::scores::main_scores;
use super::svg::{self, Pt, Series};
use super::{f, ordered, strings};
use crate::io::write_csv_atomic;
use crate::stats;

/// One method's profile: `(tau, fraction of runs above tau)` over the grid.
#[derive(Clone, Debug)]
pub struct Profile {
    /// The method profiled.
    pub method: String,
    /// 41 points `(tau, fraction)`, tau evenly from the experiment's lowest to its highest focal score.
    pub points: Vec<(f64, f64)>,
}

/// The profiles of `experiment`'s methods over 41 equally spaced taus from the lowest to the
/// highest score of the experiment; empty without a finite score.
pub fn profiles(data: &Data, experiment: &str) -> Vec<Profile> {
    let scores = main_scores(data, experiment);
    let all: Vec<f64> = scores
        .iter()
        .map(|s| s.focal)
        .filter(|v| v.is_finite())
        .collect();
    if all.is_empty() {
        return Vec::new();
    }
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let taus: Vec<f64> = (0..=40).map(|i| lo + (hi - lo) * i as f64 / 40.0).collect();
    ordered(scores.iter().map(|s| s.method.clone()))
        .into_iter()
        .map(|m| {
            let (_, mat) = matrix(&scores, &m);
            let prof = stats::performance_profile(&mat, &taus);
            Profile {
                method: m,
                points: taus.iter().copied().zip(prof).collect(),
            }
        })
        .collect()
}

/// `profiles.csv`: one row per (method, tau).
pub fn write_csv(path: &Path, profiles: &[(String, Vec<Profile>)]) -> Result<()> {
    write_csv_atomic(
        path,
        &strings(&["experiment", "method", "tau", "fraction_above"]),
        profiles.iter().flat_map(|(e, ps)| {
            ps.iter().flat_map(move |p| {
                p.points
                    .iter()
                    .map(move |(t, v)| vec![e.clone(), p.method.clone(), f(*t), f(*v)])
            })
        }),
    )
}

/// The profile plot of experiment `e`.
pub fn section(page: &mut Page, e: &str, profiles: &[Profile]) {
    if profiles.is_empty() {
        return;
    }
    let series: Vec<Series> = profiles
        .iter()
        .map(|p| Series {
            name: p.method.clone(),
            points: p
                .points
                .iter()
                .map(|(t, v)| Pt {
                    x: *t,
                    y: *v,
                    lo: f64::NAN,
                    hi: f64::NAN,
                })
                .collect(),
        })
        .collect();
    page.plot(svg::line_chart(
        &format!("{e}: performance profile"),
        "return tau",
        "fraction of runs above tau",
        &series,
    ));
}
