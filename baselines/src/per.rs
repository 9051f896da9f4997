//! Prioritized experience replay (Schaul et al. 2016, proportional variant), as a sampler over
//! the slots of any replay buffer.
//!
//! Slot `i` has priority `p_i = (|delta_i| + eps)^alpha`; a sum tree gives `sum p` and finds the
//! slot where a running sum crosses a mass in `O(log N)`, a min tree gives `min p` for the largest
//! importance weight. A new slot gets the largest `|delta| + eps` seen so far (raised to `alpha`),
//! so it is replayed at least once soon. A batch of `n` is drawn by stratified segments: draw `k`
//! takes a uniform mass in `[k, k + 1) * sum / n` (Schaul et al., Appendix B.2.1), so every slot
//! is drawn with probability `p_i / sum p` per draw. The importance weights are
//! `w_i = (N P(i))^-beta / max_j w_j`, where `max_j w_j = (N min_j P(j))^-beta` over the `N`
//! filled slots (as RLlib's `PrioritizedReplayBuffer` computes it); `beta` moves linearly from
//! `beta` to `beta_final` over `beta_steps` steps (RLlib's `prioritized_replay_beta`,
//! `final_prioritized_replay_beta`, `prioritized_replay_beta_annealing_timesteps`).
//!
//! Sums are `f64` and every operation runs in a fixed order on one thread: the same calls give
//! the same bits on any number of threads.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::state::{StateError, StateReader, StateWriter};

/// Which replay an off-policy learner samples from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplayKind {
    /// Every stored item equally likely (the default; the learners' bits before PER).
    #[default]
    Uniform,
    /// Proportional prioritized replay with importance weights.
    Prioritized,
}

/// The prioritized-replay hyperparameters one learner passes on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PerSettings {
    /// Priority exponent, `[0, 1]` (0: uniform).
    pub alpha: f64,
    /// Importance-sampling exponent at step 0, `[0, 1]`.
    pub beta: f64,
    /// Importance-sampling exponent after `beta_steps`, `[0, 1]`.
    pub beta_final: f64,
    /// Steps over which `beta` moves linearly to `beta_final` (0: `beta_final` at once).
    pub beta_steps: usize,
    /// Added to `|TD error|` before raising to `alpha`, `> 0`.
    pub eps: f64,
}

impl Default for PerSettings {
    /// RLlib's defaults (ray 0.8.7, the authors' version, DDPG/TD3 configs) for alpha 0.6,
    /// beta 0.4, the annealing over 20000 timesteps and eps 1e-6; the final beta is Schaul et
    /// al.'s 1 (RLlib's 0.4 keeps beta constant: `per_beta_final = 0.4` gives that).
    fn default() -> Self {
        Self {
            alpha: 0.6,
            beta: 0.4,
            beta_final: 1.0,
            beta_steps: 20_000,
            eps: 1e-6,
        }
    }
}

impl PerSettings {
    /// `beta` at `step`: linear from `beta` to `beta_final` over `beta_steps`, then constant.
    pub fn beta_at(&self, step: usize) -> f64 {
        if self.beta_steps == 0 || step >= self.beta_steps {
            return self.beta_final;
        }
        let f = step as f64 / self.beta_steps as f64;
        self.beta + f * (self.beta_final - self.beta)
    }

    /// Check ranges; returns `(field, allowed, value)` of the first bad one (config keys
    /// `per_alpha`, `per_beta`, `per_beta_final`, `per_eps`).
    pub fn check(&self) -> Result<(), (&'static str, &'static str, String)> {
        for (f, v) in [
            ("per_alpha", self.alpha),
            ("per_beta", self.beta),
            ("per_beta_final", self.beta_final),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err((f, "[0, 1]", v.to_string()));
            }
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return Err(("per_eps", "> 0 (finite)", self.eps.to_string()));
        }
        Ok(())
    }
}

/// Help texts of the replay keys every off-policy learner shares (for `eftb algos`).
pub fn help() -> Vec<(&'static str, &'static str)> {
    vec![
        (
            "replay",
            "uniform or prioritized (proportional PER, Schaul et al. 2016: sum tree, stratified draws, importance weights)",
        ),
        (
            "per_alpha",
            "PER priority exponent, [0, 1] (RLlib prioritized_replay_alpha 0.6)",
        ),
        (
            "per_beta",
            "PER importance-weight exponent at the start, [0, 1] (RLlib prioritized_replay_beta 0.4)",
        ),
        (
            "per_beta_final",
            "PER importance-weight exponent after per_beta_steps, [0, 1] (Schaul et al. 1; RLlib final_prioritized_replay_beta 0.4 keeps beta constant)",
        ),
        (
            "per_beta_steps",
            "environment steps over which beta moves linearly to per_beta_final (RLlib prioritized_replay_beta_annealing_timesteps 20000)",
        ),
        (
            "per_eps",
            "PER: added to |TD error| before the exponent, > 0 (RLlib prioritized_replay_eps 1e-6)",
        ),
    ]
}

/// Sum and min trees over `capacity` slots (rounded up to a power of two), their leaves the
/// priorities `p_i` (an empty slot: 0 in the sum tree, +inf in the min tree).
#[derive(Clone, Debug)]
pub struct Prioritized {
    settings: PerSettings,
    /// Leaves in use (slots `0..capacity`).
    capacity: usize,
    /// Leaves in the trees (a power of two `>= capacity`).
    size: usize,
    sum: Vec<f64>,
    min: Vec<f64>,
    /// The largest `|delta| + eps` seen so far (1 before any update, as RLlib starts).
    max_priority: f64,
}

impl Prioritized {
    /// Empty trees over `capacity` slots.
    pub fn new(capacity: usize, settings: PerSettings) -> Self {
        assert!(capacity > 0, "prioritized replay over no slots");
        let size = capacity.next_power_of_two();
        Self {
            settings,
            capacity,
            size,
            sum: vec![0.0; 2 * size],
            min: vec![f64::INFINITY; 2 * size],
            max_priority: 1.0,
        }
    }

    /// The hyperparameters.
    pub fn settings(&self) -> &PerSettings {
        &self.settings
    }

    /// Slots the trees cover.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The largest `|delta| + eps` seen so far.
    pub fn max_priority(&self) -> f64 {
        self.max_priority
    }

    /// `sum_i p_i` over the filled slots.
    pub fn total(&self) -> f64 {
        self.sum[1]
    }

    /// `p_i` of `slot` (0 when empty).
    pub fn priority(&self, slot: usize) -> f64 {
        self.sum[self.size + slot]
    }

    fn set(&mut self, slot: usize, p: f64, m: f64) {
        assert!(slot < self.capacity, "slot {slot} beyond {}", self.capacity);
        let mut i = self.size + slot;
        self.sum[i] = p;
        self.min[i] = m;
        while i > 1 {
            i /= 2;
            self.sum[i] = self.sum[2 * i] + self.sum[2 * i + 1];
            self.min[i] = self.min[2 * i].min(self.min[2 * i + 1]);
        }
    }

    /// A slot was (re)filled: it gets the largest priority so far.
    pub fn insert(&mut self, slot: usize) {
        let p = self.max_priority.powf(self.settings.alpha);
        self.set(slot, p, p);
    }

    /// A slot was emptied (its item evicted without a replacement).
    pub fn remove(&mut self, slot: usize) {
        self.set(slot, 0.0, f64::INFINITY);
    }

    /// New `|TD error|`s of sampled slots: `p = (|delta| + eps)^alpha`. A non-finite error
    /// leaves its slot as it was.
    pub fn update(&mut self, slots: &[usize], td_abs: &[f32]) {
        assert_eq!(slots.len(), td_abs.len());
        for (&s, &d) in slots.iter().zip(td_abs) {
            if !d.is_finite() || self.priority(s) == 0.0 {
                continue;
            }
            let raw = d.abs() as f64 + self.settings.eps;
            self.max_priority = self.max_priority.max(raw);
            let p = raw.powf(self.settings.alpha);
            self.set(s, p, p);
        }
    }

    /// The slot where the running sum of priorities (in slot order) first exceeds `mass`.
    pub fn find(&self, mut mass: f64) -> usize {
        let mut i = 1;
        while i < self.size {
            let l = 2 * i;
            if mass < self.sum[l] || self.sum[l + 1] == 0.0 {
                i = l;
            } else {
                mass -= self.sum[l];
                i = l + 1;
            }
        }
        let mut slot = i - self.size;
        // Rounding can end on an empty leaf: take the last filled one before it.
        while self.sum[self.size + slot] == 0.0 && slot > 0 {
            slot -= 1;
        }
        slot
    }

    /// Draw `n` slots by stratified segments into `slots` and their importance weights (at
    /// `step`, for `beta`) into `weights`; `filled` is the number of filled slots `N`.
    pub fn sample(
        &self,
        n: usize,
        filled: usize,
        step: usize,
        rng: &mut impl Rng,
        slots: &mut Vec<usize>,
        weights: &mut Vec<f32>,
    ) {
        let total = self.total();
        assert!(
            total > 0.0 && filled > 0,
            "sampling an empty prioritized replay"
        );
        slots.clear();
        weights.clear();
        let seg = total / n as f64;
        for k in 0..n {
            let u: f64 = rng.gen();
            let mass = ((k as f64 + u) * seg).min(total);
            slots.push(self.find(mass));
        }
        let beta = self.settings.beta_at(step);
        let nf = filled as f64;
        let max_w = (nf * self.min[1] / total).powf(-beta);
        for &s in slots.iter() {
            let w = (nf * self.priority(s) / total).powf(-beta) / max_w;
            weights.push(w as f32);
        }
    }

    /// Write the largest priority and the leaves up to the last filled one (exact bits; the
    /// empty rest of a buffer that has not wrapped yet costs nothing).
    pub fn save_state(&self, w: &mut StateWriter) -> std::io::Result<()> {
        let used = (0..self.capacity)
            .rev()
            .find(|&s| self.priority(s) > 0.0)
            .map_or(0, |s| s + 1);
        w.usize(self.capacity)?;
        w.u64(self.max_priority.to_bits())?;
        w.usize(used)?;
        for s in 0..used {
            w.u64(self.priority(s).to_bits())?;
        }
        Ok(())
    }

    /// Read back what [`Prioritized::save_state`] wrote (same capacity); `field` names it.
    pub fn load_state(&mut self, r: &mut StateReader, field: &str) -> Result<(), StateError> {
        r.expect_usize(&format!("{field} capacity"), self.capacity)?;
        let max = f64::from_bits(r.u64(&format!("{field} largest priority"))?);
        let used = r.usize(&format!("{field} filled slots"))?;
        if used > self.capacity {
            return Err(StateError::Corrupt(format!(
                "{field}: {used} filled slots of {}",
                self.capacity
            )));
        }
        let mut leaves = Vec::with_capacity(used);
        for _ in 0..used {
            let p = f64::from_bits(r.u64(&format!("{field} priorities"))?);
            if !(p.is_finite() && p >= 0.0) {
                return Err(StateError::Corrupt(format!("{field}: priority {p}")));
            }
            leaves.push(p);
        }
        if !(max.is_finite() && max > 0.0) {
            return Err(StateError::Corrupt(format!(
                "{field}: largest priority {max}"
            )));
        }
        self.max_priority = max;
        self.sum.fill(0.0);
        self.min.fill(f64::INFINITY);
        for (s, p) in leaves.into_iter().enumerate() {
            let m = if p == 0.0 { f64::INFINITY } else { p };
            self.set(s, p, m);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn with(ps: &[f64]) -> Prioritized {
        let mut t = Prioritized::new(
            ps.len(),
            PerSettings {
                alpha: 1.0,
                ..PerSettings::default()
            },
        );
        for (s, &p) in ps.iter().enumerate() {
            t.set(s, p, if p == 0.0 { f64::INFINITY } else { p });
        }
        t
    }

    #[test]
    fn frequencies_match_brute_force_probabilities() {
        // Uneven priorities over a non-power-of-two capacity, one slot empty.
        let ps = [5.0, 0.1, 1.0, 0.0, 3.0, 0.4, 2.5];
        let t = with(&ps);
        let total: f64 = ps.iter().sum();
        assert!((t.total() - total).abs() < 1e-12);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut counts, mut slots, mut w) = (vec![0usize; ps.len()], Vec::new(), Vec::new());
        let (batches, n) = (4000, 32);
        for _ in 0..batches {
            t.sample(n, 6, 0, &mut rng, &mut slots, &mut w);
            for &s in &slots {
                counts[s] += 1;
            }
        }
        let draws = (batches * n) as f64;
        let mut chi2 = 0.0;
        for (s, &p) in ps.iter().enumerate() {
            let expect = draws * p / total;
            if p == 0.0 {
                assert_eq!(counts[s], 0, "an empty slot was drawn");
                continue;
            }
            chi2 += (counts[s] as f64 - expect).powi(2) / expect;
            let freq = counts[s] as f64 / draws;
            assert!(
                (freq - p / total).abs() < 0.004,
                "slot {s}: {freq} vs {}",
                p / total
            );
        }
        // 5 degrees of freedom: P(chi2 > 20.5) < 0.001. Uniform frequencies would give ~ 1e4.
        assert!(chi2 < 20.5, "chi-square {chi2}");
    }

    /// The brute-force proportional sampler: one uniform mass over the whole sum, a linear scan
    /// of the running sum in slot order.
    fn brute_force(ps: &[f64], rng: &mut ChaCha8Rng) -> usize {
        let total: f64 = ps.iter().sum();
        let mass = rng.gen::<f64>() * total;
        let mut run = 0.0;
        for (s, &p) in ps.iter().enumerate() {
            run += p;
            if mass < run {
                return s;
            }
        }
        ps.iter().rposition(|&p| p > 0.0).unwrap()
    }

    #[test]
    fn frequencies_match_a_brute_force_sampler() {
        // Priorities from raw TD errors through `update` (alpha 0.6), a non-power-of-two
        // capacity of 13 with two slots never filled.
        let settings = PerSettings::default();
        let mut t = Prioritized::new(13, settings);
        let tds = [4.0f32, 0.05, 1.0, 0.3, 2.0, 0.0, 7.5, 0.6, 1.5, 0.2, 3.0];
        let filled: Vec<usize> = (0..13).filter(|&s| s != 3 && s != 9).collect();
        for &s in &filled {
            t.insert(s);
        }
        t.update(&filled, &tds);
        let ps: Vec<f64> = (0..13).map(|s| t.priority(s)).collect();
        for (&s, &d) in filled.iter().zip(&tds) {
            let want = (d as f64 + settings.eps).powf(settings.alpha);
            assert!((ps[s] - want).abs() < 1e-12, "slot {s}");
        }
        let (batches, n) = (5000, 64);
        let draws = batches * n;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut tree, mut brute) = (vec![0usize; 13], vec![0usize; 13]);
        let (mut slots, mut w) = (Vec::new(), Vec::new());
        for _ in 0..batches {
            t.sample(n, filled.len(), 0, &mut rng, &mut slots, &mut w);
            for &s in &slots {
                tree[s] += 1;
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for _ in 0..draws {
            brute[brute_force(&ps, &mut rng)] += 1;
        }
        assert_eq!(
            tree[3] + tree[9] + brute[3] + brute[9],
            0,
            "an empty slot was drawn"
        );
        // Two-sample chi-square over the 11 filled slots (10 degrees of freedom; P(X > 29.6)
        // = 0.001), and every frequency within 0.003 of the other sampler's.
        let mut chi2 = 0.0;
        for &s in &filled {
            let (a, b) = (tree[s] as f64, brute[s] as f64);
            chi2 += (a - b).powi(2) / (a + b);
            let (fa, fb) = (a / draws as f64, b / draws as f64);
            assert!(
                (fa - fb).abs() < 0.003,
                "slot {s}: tree {fa} brute force {fb}"
            );
        }
        assert!(chi2 < 29.6, "chi-square {chi2}: {tree:?} vs {brute:?}");
        // The test can fail: against a uniform sampler's counts it does.
        let uniform = draws as f64 / filled.len() as f64;
        let chi2_uniform: f64 = filled
            .iter()
            .map(|&s| (tree[s] as f64 - uniform).powi(2) / (tree[s] as f64 + uniform))
            .sum();
        assert!(chi2_uniform > 1000.0, "{chi2_uniform}");
    }

    #[test]
    fn the_tree_descent_is_the_linear_scan() {
        let ps = [0.7, 0.0, 2.2, 0.01, 1.3, 0.0, 0.0, 4.0, 0.5];
        let t = with(&ps);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let total: f64 = ps.iter().sum();
        for _ in 0..20_000 {
            let mass = rng.gen::<f64>() * total;
            let mut run = 0.0;
            let want = ps
                .iter()
                .position(|&p| {
                    run += p;
                    mass < run
                })
                .unwrap();
            assert_eq!(t.find(mass), want, "mass {mass}");
        }
    }

    #[test]
    fn alpha_zero_is_uniform_replay() {
        let mut t = Prioritized::new(
            10,
            PerSettings {
                alpha: 0.0,
                ..PerSettings::default()
            },
        );
        for s in 0..10 {
            t.insert(s);
        }
        // Whatever the TD errors, every priority is 1 and every importance weight 1.
        let slots: Vec<usize> = (0..10).collect();
        t.update(
            &slots,
            &[9.0, 0.0, 0.1, 3.0, 100.0, 0.5, 2.0, 0.0, 7.0, 1e-3],
        );
        assert!((0..10).all(|s| t.priority(s) == 1.0));
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut counts, mut got, mut w) = (vec![0usize; 10], Vec::new(), Vec::new());
        let (batches, n) = (2000, 50);
        for step in 0..batches {
            t.sample(n, 10, step, &mut rng, &mut got, &mut w);
            assert!(w.iter().all(|&x| x == 1.0), "{w:?}");
            for &s in &got {
                counts[s] += 1;
            }
        }
        let each = (batches * n) as f64 / 10.0;
        let chi2: f64 = counts
            .iter()
            .map(|&c| (c as f64 - each).powi(2) / each)
            .sum();
        // 9 degrees of freedom, P(X > 27.9) = 0.001.
        assert!(chi2 < 27.9, "{counts:?}");
    }

    #[test]
    fn importance_weights_are_the_brute_force_formula() {
        let ps = [5.0, 0.1, 1.0, 3.0, 0.4];
        let mut t = with(&ps);
        t.settings.beta = 0.3;
        t.settings.beta_final = 0.9;
        t.settings.beta_steps = 100;
        let total: f64 = ps.iter().sum();
        let n = ps.len() as f64;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut slots, mut w) = (Vec::new(), Vec::new());
        for step in [0usize, 50, 100, 500] {
            let beta = 0.3 + (0.9 - 0.3) * (step.min(100) as f64 / 100.0);
            assert!((t.settings.beta_at(step) - beta).abs() < 1e-12);
            t.sample(64, ps.len(), step, &mut rng, &mut slots, &mut w);
            let max_w = ps
                .iter()
                .map(|p| (n * p / total).powf(-beta))
                .fold(0.0f64, f64::max);
            for (&s, &wi) in slots.iter().zip(&w) {
                let want = (n * ps[s] / total).powf(-beta) / max_w;
                assert!((wi as f64 - want).abs() < 1e-6, "{wi} vs {want}");
            }
            assert!(w.iter().all(|&x| x > 0.0 && x <= 1.0));
        }
    }

    #[test]
    fn new_slots_get_the_largest_priority_and_updates_follow_td_errors() {
        let mut t = Prioritized::new(
            4,
            PerSettings {
                alpha: 0.5,
                eps: 0.01,
                ..PerSettings::default()
            },
        );
        t.insert(0);
        assert_eq!(t.priority(0), 1.0);
        t.update(&[0], &[3.99]);
        assert!((t.max_priority() - 4.0).abs() < 1e-6);
        assert!((t.priority(0) - 2.0).abs() < 1e-6);
        t.insert(1);
        assert!((t.priority(1) - 2.0).abs() < 1e-6);
        t.remove(1);
        assert_eq!(t.priority(1), 0.0);
        assert!((t.total() - 2.0).abs() < 1e-6);
    }

    #[test]
    fn state_round_trips() {
        use crate::state::{verify, StateReader, StateWriter};
        let mut t = with(&[1.0, 2.0, 0.0]);
        t.max_priority = 2.5;
        let mut buf = Vec::new();
        {
            let mut w = StateWriter::new(&mut buf);
            t.save_state(&mut w).unwrap();
            w.finish().unwrap();
        }
        let len = verify(&mut buf.as_slice()).unwrap();
        let mut back = Prioritized::new(3, t.settings);
        back.load_state(&mut StateReader::new(&mut buf.as_slice(), len), "per")
            .unwrap();
        assert_eq!(back.sum, t.sum);
        assert_eq!(back.min, t.min);
        assert_eq!(back.max_priority, 2.5);
    }

    #[test]
    fn bad_ranges_name_the_key() {
        let s = PerSettings {
            alpha: 1.5,
            ..PerSettings::default()
        };
        assert_eq!(s.check().unwrap_err().0, "per_alpha");
        let s = PerSettings {
            beta: -0.1,
            ..PerSettings::default()
        };
        assert_eq!(
            s.check().unwrap_err(),
            ("per_beta", "[0, 1]", "-0.1".into())
        );
    }
}
