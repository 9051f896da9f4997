//! Adam (Kingma & Ba) over a flat parameter vector, with bias correction.

use serde::{Deserialize, Serialize};

use crate::state::{StateError, StateReader, StateWriter};

/// Gradients smaller than this count as zero, and moments smaller than [`TINY_MOMENT`] become
/// zero. Subnormal floats take a microcode assist on x86, about a hundred times the cost of a
/// normal operation, and a long run drives some moments there: a weight whose gradient is (near)
/// zero, a dead unit's, has `m` and `v` decaying geometrically through the subnormal range (`v`
/// by 0.999 a step: some 50,000 updates to cross it), and a gradient below 1e-19 squares into it.
/// On `driving/ring` at episode 350 (a million updates) `Adam::step` had grown to 51 % of the
/// training time. With these two thresholds no operand or result of the step is subnormal
/// (`|g| >= 1e-15` gives `k2 g^2 >= 1e-33`; moments `>= 1e-30` stay normal when decayed), and
/// what they drop is far below anything that moves a parameter: the step is
/// `lr m / (sqrt(v) + eps)` with `eps = 1e-8`, so a flushed moment changes it by under 1e-22.
pub const TINY_GRAD: f32 = 1e-15;
/// See [`TINY_GRAD`].
pub const TINY_MOMENT: f32 = 1e-30;

/// Adam's state for one flat parameter vector: the rates, the step count and both moment vectors
/// (each as long as the parameters).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Step size (the learner's `actor_lr`, `critic_lr` or `lr`).
    pub lr: f32,
    /// Decay of the first moment (0.9).
    pub beta1: f32,
    /// Decay of the second moment (0.999).
    pub beta2: f32,
    /// Added to `sqrt(v)` in the denominator (1e-8; MAPPO sets its `adam_eps`).
    pub eps: f32,
    t: u64,
    m: Vec<f32>,
    v: Vec<f32>,
    /// AMSGrad's running maximum of `v` (empty: plain Adam). See [`Adam::amsgrad`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    vmax: Vec<f32>,
}

impl Adam {
    /// Adam with the usual `beta1 = 0.9`, `beta2 = 0.999`, `eps = 1e-8` for `n` parameters.
    pub fn new(n: usize, lr: f32) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: vec![0.0; n],
            v: vec![0.0; n],
            vmax: Vec::new(),
        }
    }

    /// AMSGrad in the form of ToM2C's `SharedAdam` (`UnrealTracking/ToM2C`, `shared_optim.py`
    /// 90-190, `amsgrad=True`): `vmax = max(vmax, v)` and `params -= lr sqrt(1 - b2^t) / (1 -
    /// b1^t) * m / (sqrt(vmax) + eps)`, so `eps` is added to the uncorrected root (PyTorch's own
    /// `Adam` adds it to the corrected one).
    pub fn amsgrad(n: usize, lr: f32, eps: f32) -> Self {
        Self {
            eps,
            vmax: vec![0.0; n],
            ..Self::new(n, lr)
        }
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// Write the step count and both moments (the rates come from the configuration).
    pub fn save_state(&self, w: &mut StateWriter) -> std::io::Result<()> {
        w.u64(self.t)?;
        w.f32s(&self.m)?;
        w.f32s(&self.v)?;
        if !self.vmax.is_empty() {
            w.f32s(&self.vmax)?;
        }
        Ok(())
    }

    /// Read back what [`Adam::save_state`] wrote; `field` names this optimiser in errors.
    pub fn load_state(&mut self, r: &mut StateReader, field: &str) -> Result<(), StateError> {
        self.t = r.u64(&format!("{field} step"))?;
        r.f32s_exact(&format!("{field} first moment"), &mut self.m)?;
        r.f32s_exact(&format!("{field} second moment"), &mut self.v)?;
        if !self.vmax.is_empty() {
            r.f32s_exact(&format!("{field} AMSGrad maximum"), &mut self.vmax)?;
        }
        Ok(())
    }

    /// One descent step: `params -= lr * m_hat / (sqrt(v_hat) + eps)`.
    pub fn step(&mut self, params: &mut [f32], grad: &[f32]) {
        assert_eq!(
            params.len(),
            self.m.len(),
            "Adam built for another parameter count"
        );
        assert_eq!(grad.len(), self.m.len(), "gradient has the wrong length");
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.t.min(i32::MAX as u64) as i32);
        let c2 = 1.0 - b2.powi(self.t.min(i32::MAX as u64) as i32);
        let step = self.lr / c1;
        let c2s = c2.sqrt();
        let (k1, k2, eps) = (1.0 - b1, 1.0 - b2, self.eps);
        // Indexed over slices of one length so the loop vectorises (sqrt and division are
        // exact per lane: the same bits as one value at a time).
        let n = params.len();
        if !self.vmax.is_empty() {
            self.step_amsgrad(params, grad, c1, c2s);
            return;
        }
        let (m, v, g) = (&mut self.m[..n], &mut self.v[..n], &grad[..n]);
        for i in 0..n {
            // No subnormal operand or result anywhere below (see `TINY_GRAD`).
            let gi = if g[i].abs() < TINY_GRAD { 0.0 } else { g[i] };
            let mi = b1 * m[i] + k1 * gi;
            let vi = b2 * v[i] + k2 * gi * gi;
            m[i] = if mi.abs() < TINY_MOMENT { 0.0 } else { mi };
            v[i] = if vi < TINY_MOMENT { 0.0 } else { vi };
            params[i] -= step * m[i] / (v[i].sqrt() / c2s + eps);
        }
    }

    fn step_amsgrad(&mut self, params: &mut [f32], grad: &[f32], c1: f32, c2s: f32) {
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let (k1, k2) = (1.0 - b1, 1.0 - b2);
        let step = self.lr * c2s / c1;
        let n = params.len();
        let (m, v, vm, g) = (
            &mut self.m[..n],
            &mut self.v[..n],
            &mut self.vmax[..n],
            &grad[..n],
        );
        for i in 0..n {
            let gi = if g[i].abs() < TINY_GRAD { 0.0 } else { g[i] };
            let mi = b1 * m[i] + k1 * gi;
            let vi = b2 * v[i] + k2 * gi * gi;
            m[i] = if mi.abs() < TINY_MOMENT { 0.0 } else { mi };
            v[i] = if vi < TINY_MOMENT { 0.0 } else { vi };
            vm[i] = vm[i].max(v[i]);
            params[i] -= step * m[i] / (vm[i].sqrt() + eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimises_a_quadratic() {
        // f(x) = sum (x_i - i)^2
        let mut x = vec![5.0f32, -3.0, 0.5];
        let mut opt = Adam::new(3, 0.05);
        for _ in 0..2000 {
            let g: Vec<f32> = x
                .iter()
                .enumerate()
                .map(|(i, v)| 2.0 * (v - i as f32))
                .collect();
            opt.step(&mut x, &g);
        }
        for (i, v) in x.iter().enumerate() {
            assert!((v - i as f32).abs() < 1e-2, "x[{i}] = {v}");
        }
    }

    #[test]
    fn moments_never_go_subnormal() {
        // A weight whose gradient vanishes: its moments decay to exactly zero, never through
        // the subnormal range; a tiny gradient counts as none.
        let mut x = vec![0.5f32, 0.5, 0.5];
        let mut opt = Adam::new(3, 1e-3);
        opt.step(&mut x, &[1e-3, 1e-18, -2.0]);
        for _ in 0..200_000 {
            opt.step(&mut x, &[0.0, 1e-20, 0.0]);
            assert!(opt.m.iter().chain(&opt.v).all(|a| !a.is_subnormal()));
        }
        assert_eq!(opt.m, [0.0; 3]);
        assert_eq!(opt.v, [0.0; 3]);
        // The 1e-18 gradient moved nothing: its moments were zero throughout.
        assert_eq!(x[1], 0.5);
        assert!(x.iter().all(|p| p.is_normal()));
    }

    #[test]
    fn amsgrad_keeps_the_largest_second_moment() {
        // SharedAdam's form: the first step is lr * g / (|g| + eps) (sqrt(c2)/c1 * (1-b1) g /
        // (sqrt((1-b2) g^2) + eps) with c1 = 1 - b1, c2 = 1 - b2); after a large gradient a
        // small one moves the parameter by less than plain Adam would.
        let mut x = vec![1.0f32];
        let mut opt = Adam::amsgrad(1, 0.1, 1e-3);
        opt.step(&mut x, &[2.0]);
        let c2s = (1.0f32 - 0.999).sqrt();
        let want = 1.0 - 0.1 * c2s / 0.1 * 0.1 * 2.0 / (c2s * 2.0 + 1e-3);
        assert!((x[0] - want).abs() < 1e-6, "{} vs {want}", x[0]);
        let mut plain = Adam::new(1, 0.1);
        let mut y = vec![1.0f32];
        plain.step(&mut y, &[2.0]);
        let (x1, y1) = (x[0], y[0]);
        opt.step(&mut x, &[1e-3]);
        plain.step(&mut y, &[1e-3]);
        assert!(opt.vmax[0] >= opt.v[0] && opt.vmax[0] > 0.0);
        assert!((x1 - x[0]).abs() <= (y1 - y[0]).abs() + 1e-7);
    }

    #[test]
    fn first_step_moves_by_lr() {
        // With bias correction the first step is lr * sign(g).
        let mut x = vec![1.0f32, 1.0];
        let mut opt = Adam::new(2, 0.1);
        opt.step(&mut x, &[3.0, -0.001]);
        assert!((x[0] - 0.9).abs() < 1e-5);
        assert!((x[1] - 1.1).abs() < 1e-3);
    }
}
