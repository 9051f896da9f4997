//! One score per evaluation run (`scores.csv`): the thinking agent's mean return over the run's
//! evaluation societies; the scores the tables use; methods that are silently the same method.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;

use super::load::{Data, Score};
use super::{f, strings};
use crate::io::write_csv_atomic;

/// The methods of experiment `e` whose scores equal another method's bit for bit in every run
/// (the same n and training seed, `proposed` at noise 0; each evaluation society's return),
/// grouped, in the table's order. Groups of two or more only.
pub fn identical_methods(scores: &[Score], e: &str) -> Vec<Vec<String>> {
    type Runs = BTreeMap<(u64, u64), Vec<u64>>;
    let mut by_method: Vec<(String, Runs)> = Vec::new();
    for s in scores
        .iter()
        .filter(|s| s.experiment == e && (s.method != "proposed" || s.noise == 0.0))
    {
        let bits = s.per_seed.iter().map(|v| v.to_bits()).collect();
        match by_method.iter_mut().find(|(m, _)| *m == s.method) {
            Some((_, runs)) => {
                runs.insert((s.n, s.seed), bits);
            }
            None => by_method.push((s.method.clone(), BTreeMap::from([((s.n, s.seed), bits)]))),
        }
    }
    let mut groups: Vec<(Runs, Vec<String>)> = Vec::new();
    for (m, runs) in by_method {
        match groups.iter_mut().find(|(r, _)| *r == runs) {
            Some((_, g)) => g.push(m),
            None => groups.push((runs, vec![m])),
        }
    }
    groups
        .into_iter()
        .filter(|(_, g)| g.len() > 1)
        .map(|(_, g)| g)
        .collect()
}

/// A method as the tables name it: `proposed` at the suite's lowest noise level is `proposed`;
/// other noise levels appear in the noise study only.
pub fn main_scores(data: &Data, experiment: &str) -> Vec<Score> {
    let min_noise = data
        .scores
        .iter()
        .filter(|s| s.experiment == experiment && s.method == "proposed")
        .map(|s| s.noise)
        .fold(f64::INFINITY, f64::min);
    data.scores
        .iter()
        .filter(|s| s.experiment == experiment && (s.method != "proposed" || s.noise == min_noise))
        .cloned()
        .collect()
}

/// `scores.csv`: one row per evaluation run.
pub fn write_csv(path: &Path, data: &Data) -> Result<()> {
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "env",
            "method",
            "n",
            "noise",
            "seed",
            "focal_return",
            "mean_return",
            "eval_seeds",
            "run",
        ]),
        data.scores.iter().map(|s| {
            vec![
                s.experiment.clone(),
                s.env.clone(),
                s.method.clone(),
                s.n.to_string(),
                f(s.noise),
                s.seed.to_string(),
                f(s.focal),
                f(s.all),
                s.per_seed.len().to_string(),
                s.run.clone(),
            ]
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::fixtures::{data, score};

    /// Methods that are silently the same method are found: equal in every run, not in one.
    #[test]
    fn bit_identical_methods_are_grouped() {
        let d = data(vec![
            score("without", 0, vec![1.0, 2.0]),
            score("proposed", 0, vec![3.0, 4.0]),
            score("fce", 0, vec![3.0, 4.0]),
            score("oracle", 0, vec![3.0, 4.0]),
            score("without", 1, vec![1.0, 2.0]),
            score("proposed", 1, vec![5.0, 6.0]),
            score("fce", 1, vec![5.0, 6.0]),
            score("oracle", 1, vec![5.0, 6.0 + 1e-12]),
        ]);
        assert_eq!(
            identical_methods(&d.scores, "e"),
            vec![vec!["proposed".to_string(), "fce".to_string()]]
        );
        // `without` equals nobody: the same scores at both seeds are not another method's.
        assert!(identical_methods(&d.scores[..1], "e").is_empty());
    }
}
