//! How character inference scores the discrete part of an observed action.
//!
//! A policy with a discrete part outputs a proto-action `x in [-1, 1]` that the post-processor
//! `g` cuts into `n` even bins ([`crate::td3::post_process`]). Two scores of an observed value
//! `k` are offered:
//!
//! - [`DiscreteScore::Penalty`], the paper's (Appendix F): `-w |x*_k - x|` when `g(x) != k`
//!   (`x*_k` the centre of `k`'s bin), 0 otherwise. Inside the observed bin it is flat, so once
//!   every observed value is reproduced it has no gradient and its maximum is a region of
//!   characters, not one: with a continuous part beside it (the paper's driving task) the
//!   Gaussian term still identifies the character, but on a purely discrete action it cannot.
//! - [`DiscreteScore::Categorical`]: the log-probability of `k` under the behaviour model "the
//!   proto-action plus Gaussian noise of std `s`, clamped to `[-1, 1]`, then `g`" (the model of
//!   the continuous part, `N(mu, s^2)`, carried to the proto-action):
//!   `P(k) = Phi((hi_k - x) / s) - Phi((lo_k - x) / s)`, the bin `[lo_k, hi_k)` with the outer
//!   edges at `-inf` and `+inf` (the clamp puts everything beyond `±1` into the end bins). It is
//!   a categorical over the `n` values (an ordered probit), smooth in `x`, with gradient
//!   `d ln P / d x = (phi(a) - phi(b)) / (s P)`, `a, b` the standardised edges; its temperature
//!   is `s`. Computed in f64 from log tails, so it stays finite however far `x` is from `k`'s bin.

/// The score of the discrete part (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DiscreteScore {
    /// The paper's penalty, weight `weight` (0: the discrete part is not scored).
    Penalty {
        /// `w >= 0`, times `|x* - abar|` when the proto-action's value is not the observed one.
        weight: f32,
    },
    /// The ordered-probit categorical with std `sigma` on the proto-action, its log-probability
    /// times `weight` (1: the likelihood itself).
    Categorical {
        /// Std of the ordered-probit noise on the proto-action, `> 0` (its temperature).
        sigma: f32,
        /// Multiplier of the log-probability.
        weight: f32,
    },
}

impl DiscreteScore {
    /// The weight of the discrete term.
    pub fn weight(&self) -> f32 {
        match *self {
            Self::Penalty { weight } | Self::Categorical { weight, .. } => weight,
        }
    }

    /// Refuse parameters that cannot score: a negative or non-finite weight or std.
    pub fn validate(&self) -> Result<(), String> {
        let w = self.weight();
        if !(w.is_finite() && w >= 0.0) {
            return Err(format!("discrete_weight = {w}: must be >= 0"));
        }
        if let Self::Categorical { sigma, .. } = *self {
            if !(sigma.is_finite() && sigma > 0.0) {
                return Err(format!(
                    "sigma = {sigma}: the categorical likelihood needs a std > 0"
                ));
            }
        }
        Ok(())
    }

    /// `(score, d score / d x)` of observed value index `k` (0-based) of `n` at proto-action
    /// `x`.
    pub fn score(&self, x: f32, k: usize, n: usize) -> (f64, f32) {
        let width = 2.0 / n as f32;
        match *self {
            Self::Penalty { weight } => {
                let idx = ((n as f32) * (x + 1.0) / 2.0).floor() as i64;
                if idx.clamp(0, n as i64 - 1) as usize == k {
                    (0.0, 0.0)
                } else {
                    // As `td3::proto_bin_centre`, to the bit.
                    let centre = (2.0 * k as f32 + 1.0) / n as f32 - 1.0;
                    (
                        -(weight * (centre - x).abs()) as f64,
                        weight * (centre - x).signum(),
                    )
                }
            }
            Self::Categorical { sigma, weight } => {
                let lo = if k == 0 {
                    f64::NEG_INFINITY
                } else {
                    -1.0 + (width * k as f32) as f64
                };
                let hi = if k + 1 == n {
                    f64::INFINITY
                } else {
                    -1.0 + (width * (k + 1) as f32) as f64
                };
                let (lp, d) = ln_interval_prob(x as f64, lo, hi, sigma as f64);
                (weight as f64 * lp, (weight as f64 * d) as f32)
            }
        }
    }
}

/// `ln phi(z)`, the standard normal log-density.
fn ln_phi(z: f64) -> f64 {
    -0.5 * z * z - 0.5 * (2.0 * std::f64::consts::PI).ln()
}

/// `ln Q(z) = ln P(Z > z)` for a standard normal `Z`, accurate in the far tail.
fn ln_upper_tail(z: f64) -> f64 {
    if z == f64::INFINITY {
        return f64::NEG_INFINITY;
    }
    if z < 30.0 {
        (0.5 * libm::erfc(z / std::f64::consts::SQRT_2)).ln()
    } else {
        // Q(z) = phi(z) / z (1 - 1/z^2 + 3/z^4 - 15/z^6 + ...); at z >= 30 the next term is
        // below 1e-10 of the sum.
        let z2 = z * z;
        ln_phi(z) - z.ln() + (1.0 - 1.0 / z2 + 3.0 / (z2 * z2) - 15.0 / (z2 * z2 * z2)).ln()
    }
}

/// `ln (e^a - e^b)` for `a >= b`.
fn ln_diff_exp(a: f64, b: f64) -> f64 {
    if b == f64::NEG_INFINITY {
        a
    } else {
        a + (-(b - a).exp()).ln_1p()
    }
}

/// `(ln P, d ln P / d x)` for `P = P(lo <= x + s Z < hi)`, `Z` standard normal.
pub fn ln_interval_prob(x: f64, lo: f64, hi: f64, s: f64) -> (f64, f64) {
    let (a, b) = ((lo - x) / s, (hi - x) / s);
    // Work in the tail where the interval lies, so neither term rounds to 1.
    let lp = if a > 0.0 {
        ln_diff_exp(ln_upper_tail(a), ln_upper_tail(b))
    } else if b < 0.0 {
        ln_diff_exp(ln_upper_tail(-b), ln_upper_tail(-a))
    } else {
        // The interval holds x: P = 1 - Q(-a) - Q(b), at least 1 - 2 Q(0) = 0 only in the limit.
        let q = ln_upper_tail(-a).exp() + ln_upper_tail(b).exp();
        (-q).ln_1p()
    };
    // dP/dx = (phi(a) - phi(b)) / s; each term divided by P in log space.
    let term = |z: f64| {
        if z.is_infinite() {
            0.0
        } else {
            (ln_phi(z) - lp).exp()
        }
    };
    (lp, (term(a) - term(b)) / s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// P(k) over the n bins sums to 1, at any x and s.
    #[test]
    fn the_categorical_is_a_distribution() {
        for &n in &[2usize, 3, 5] {
            for &s in &[0.05f32, 0.4, 2.0] {
                for &x in &[-1.0f32, -0.31, 0.0, 0.77, 1.0] {
                    let d = DiscreteScore::Categorical {
                        sigma: s,
                        weight: 1.0,
                    };
                    let total: f64 = (0..n).map(|k| d.score(x, k, n).0.exp()).sum();
                    assert!((total - 1.0).abs() < 1e-9, "n {n} s {s} x {x}: {total}");
                }
            }
        }
    }

    /// The derivative matches central finite differences, near and far from the bin.
    #[test]
    fn the_categorical_gradient_matches_finite_differences() {
        for &(x, lo, hi, s) in &[
            (0.1, -0.2, 0.2, 0.4),
            (0.9, -0.2, 0.2, 0.05),
            (-0.95, 0.6, f64::INFINITY, 0.02),
            (0.3, f64::NEG_INFINITY, -0.6, 0.4),
        ] {
            let (lp, d) = ln_interval_prob(x, lo, hi, s);
            assert!(lp.is_finite() && lp <= 0.0, "{lp}");
            let h = 1e-6;
            let fd = (ln_interval_prob(x + h, lo, hi, s).0 - ln_interval_prob(x - h, lo, hi, s).0)
                / (2.0 * h);
            assert!(
                (fd - d).abs() <= 1e-5 * fd.abs().max(1.0),
                "x {x} [{lo}, {hi}) s {s}: {d} vs {fd}"
            );
        }
    }

    /// Far in the tail (a bin 77 standard deviations away) the log-probability is finite and
    /// agrees with the tail's asymptote.
    #[test]
    fn far_tails_stay_finite() {
        let (lp, d) = ln_interval_prob(-1.0, 0.54, 1.0, 0.02);
        assert!(lp.is_finite() && d.is_finite() && d > 0.0);
        let z: f64 = 77.0;
        let asymptote = ln_phi(z) - z.ln();
        assert!((lp - asymptote).abs() < 1e-3, "{lp} vs {asymptote}");
    }

    /// The penalty is the paper's: 0 inside the observed bin, w |centre - x| outside.
    #[test]
    fn the_penalty_is_flat_inside_the_bin() {
        let p = DiscreteScore::Penalty { weight: 2.0 };
        assert_eq!(p.score(0.1, 2, 5), (0.0, 0.0));
        let (v, d) = p.score(0.9, 2, 5);
        assert!((v + 1.8).abs() < 1e-6 && d == -2.0, "{v} {d}");
    }
}
