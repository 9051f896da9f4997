//! Sharding a suite across machines (`eftb suite run --shard i/N`): whole families of runs
//! (an experiment's training seed with every run that depends on it), dealt round-robin.

use std::collections::BTreeSet;

use super::plan::Run;

/// Parse `i/N` (0-based shard i of N).
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("--shard {s}: write i/N, e.g. 0/4"))?;
    let i: usize = i
        .trim()
        .parse()
        .map_err(|_| format!("--shard {s}: i is not a number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("--shard {s}: N is not a number"))?;
    if n == 0 || i >= n {
        return Err(format!("--shard {s}: allowed 0 <= i < N"));
    }
    Ok((i, n))
}

/// The runs of shard `i` of `n`: whole families (experiment, training seed), dealt round-robin
/// in the sorted order of the families.
pub fn shard(runs: &[Run], i: usize, n: usize) -> Vec<Run> {
    let families: Vec<String> = runs
        .iter()
        .map(Run::family)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    runs.iter()
        .filter(|r| {
            let k = families.iter().position(|f| *f == r.family()).unwrap_or(0);
            k % n == i
        })
        .cloned()
        .collect()
}
