//! A small f32 multi-layer perceptron with hand-written forward and backward passes.
//!
//! All parameters live in one flat vector (layer by layer: weights row-major `out x in`, then
//! biases), so the optimiser, soft target updates and save/load are loops over one slice. The
//! products go through the crate's `gemm` module (single-threaded, so it never competes with rayon), whose
//! arithmetic makes a row's output independent of the batch it is in: acting on one agent gives
//! the bits of that agent's row in a batched forward.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::gemm::{gemm, Add};

/// Elementwise activation after a linear layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    /// `y = x` (linear output layers).
    Identity,
    /// `y = max(x, 0)` (hidden layers).
    Relu,
    /// `y = tanh(x)`, in `(-1, 1)` (TD3's actor output).
    Tanh,
    /// `y = x` for `x > 0`, else `0.01 x` (PyTorch's `leaky_relu` default slope; ToM2C's
    /// `reduce_dim` layer and its actor's logit).
    LeakyRelu,
}

/// The negative slope of [`Activation::LeakyRelu`] (`torch.nn.functional.leaky_relu`'s 0.01).
pub const LEAKY_SLOPE: f32 = 0.01;

impl Activation {
    #[inline]
    fn apply(self, v: f32) -> f32 {
        match self {
            Activation::Identity => v,
            Activation::Relu => v.max(0.0),
            Activation::Tanh => v.tanh(),
            Activation::LeakyRelu => {
                if v > 0.0 {
                    v
                } else {
                    LEAKY_SLOPE * v
                }
            }
        }
    }

    /// Derivative expressed through the activation's output `y`.
    #[inline]
    pub(crate) fn deriv_from_output(self, y: f32) -> f32 {
        match self {
            Activation::Identity => 1.0,
            Activation::Relu => {
                if y > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Activation::Tanh => 1.0 - y * y,
            // The output has the input's sign (the slope is positive).
            Activation::LeakyRelu => {
                if y > 0.0 {
                    1.0
                } else {
                    LEAKY_SLOPE
                }
            }
        }
    }

    /// Second derivative expressed through the activation's output `y` (0 for ReLU, whose
    /// derivative is piecewise constant: the almost-everywhere derivative).
    #[inline]
    pub(crate) fn second_deriv_from_output(self, y: f32) -> f32 {
        match self {
            Activation::Identity | Activation::Relu | Activation::LeakyRelu => 0.0,
            Activation::Tanh => -2.0 * y * (1.0 - y * y),
        }
    }
}

/// An [`Mlp`] with each layer's `W^T` laid out once (`in x out`, row-major), for a network
/// that acts many times between two updates (a rollout's policy): gemm reads `W^T` without
/// packing it on every call, which [`Mlp::forward`] does from 8 rows on. The packed layout is
/// the one gemm would build, so the outputs are the same bits as [`Mlp::forward`]'s.
#[derive(Clone, Debug)]
pub struct FrozenMlp<'a> {
    mlp: &'a Mlp,
    /// Each layer's `W^T`, one after another.
    wt: Vec<f32>,
    /// Where each layer's `W^T` starts in `wt`.
    at: Vec<usize>,
}

impl<'a> FrozenMlp<'a> {
    /// `mlp`'s weights transposed.
    pub fn new(mlp: &'a Mlp) -> Self {
        let (mut wt, mut at) = (Vec::with_capacity(mlp.params.len()), Vec::new());
        for l in 0..mlp.n_layers() {
            let (din, dout) = (mlp.sizes[l], mlp.sizes[l + 1]);
            let (wo, _) = mlp.layer_offsets(l);
            at.push(wt.len());
            let w = &mlp.params[wo..wo + din * dout];
            for i in 0..din {
                wt.extend((0..dout).map(|o| w[o * din + i]));
            }
        }
        Self { mlp, wt, at }
    }

    /// [`Mlp::forward`] from the transposed weights: the same output.
    pub fn forward<'c>(&self, x: &[f32], batch: usize, cache: &'c mut MlpCache) -> &'c [f32] {
        let m = self.mlp;
        m.forward_layers(x, batch, cache, |l| {
            let n = m.sizes[l] * m.sizes[l + 1];
            (&self.wt[self.at[l]..self.at[l] + n], m.sizes[l + 1], 1)
        })
    }
}

/// A fully connected network `sizes[0] -> sizes[1] -> ... -> sizes[L]`, with `hidden` after every
/// layer but the last and `output` after the last.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    /// Layer widths, input first: `sizes[0]` inputs, `sizes[L]` outputs, at least two entries, all positive.
    pub sizes: Vec<usize>,
    /// Activation after every layer but the last.
    pub hidden: Activation,
    /// Activation after the last layer (`Identity` for critics and Q networks, `Tanh` for TD3's actor).
    pub output: Activation,
    /// All parameters, layer by layer: `W_l` (row-major, `out x in`) then `b_l`.
    pub params: Vec<f32>,
}

/// Activations kept by [`Mlp::forward`] for [`Mlp::backward`]; reuse one per network and batch
/// size to avoid allocations.
#[derive(Clone, Debug, Default)]
pub struct MlpCache {
    pub(crate) batch: usize,
    /// `acts[0]` is the input, `acts[l + 1]` the output of layer `l` after its activation.
    pub(crate) acts: Vec<Vec<f32>>,
    /// Gradient buffers for the backward pass (two ping-pong buffers).
    delta: Vec<f32>,
    delta_prev: Vec<f32>,
}

impl MlpCache {
    /// The network output of the last forward pass (`batch x out`).
    pub fn output(&self) -> &[f32] {
        self.acts.last().map_or(&[], |v| v.as_slice())
    }

    /// Rows of the last forward pass (0 before any).
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Activations of the last forward pass: 0 is the input, `l + 1` the output of layer `l`.
    pub fn activations(&self, l: usize) -> &[f32] {
        &self.acts[l]
    }
}

impl Mlp {
    /// A network with PyTorch's default initialisation (`U(-1/sqrt(in), 1/sqrt(in))` for weights
    /// and biases), drawn from `seed`.
    pub fn new(sizes: &[usize], hidden: Activation, output: Activation, seed: u64) -> Self {
        assert!(
            sizes.len() >= 2,
            "an MLP needs at least an input and an output size"
        );
        assert!(
            sizes.iter().all(|&s| s > 0),
            "MLP layer sizes must be positive"
        );
        let n_params = sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
        let mut params = Vec::with_capacity(n_params);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for w in sizes.windows(2) {
            let bound = 1.0 / (w[0] as f32).sqrt();
            for _ in 0..w[0] * w[1] + w[1] {
                params.push(rng.gen_range(-bound..bound));
            }
        }
        Self {
            sizes: sizes.to_vec(),
            hidden,
            output,
            params,
        }
    }

    /// Width of one input row (`sizes[0]`).
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Width of one output row (the last of `sizes`).
    pub fn output_dim(&self) -> usize {
        *self.sizes.last().expect("non-empty")
    }

    /// Length of [`Mlp::params`] (every weight and bias).
    pub fn n_params(&self) -> usize {
        self.params.len()
    }

    /// Linear layers (`sizes.len() - 1`).
    pub fn n_layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// Offsets of layer `l`'s weights and biases in [`Mlp::params`].
    pub(crate) fn layer_offsets(&self, l: usize) -> (usize, usize) {
        let mut off = 0;
        for w in self.sizes.windows(2).take(l) {
            off += w[0] * w[1] + w[1];
        }
        (off, off + self.sizes[l] * self.sizes[l + 1])
    }

    pub(crate) fn act(&self, l: usize) -> Activation {
        if l + 1 == self.n_layers() {
            self.output
        } else {
            self.hidden
        }
    }

    /// Forward a batch (`batch x input_dim`, row-major); returns the output (`batch x out`),
    /// also kept in `cache` for [`Mlp::backward`].
    pub fn forward<'c>(&self, x: &[f32], batch: usize, cache: &'c mut MlpCache) -> &'c [f32] {
        self.forward_layers(x, batch, cache, |l| {
            let (wo, bo) = self.layer_offsets(l);
            // B = W^T (din x dout): row stride 1, column stride din (gemm packs it).
            (&self.params[wo..bo], 1, self.sizes[l])
        })
    }

    /// The layer loop of [`Mlp::forward`] and [`FrozenMlp::forward`]: `weights(l)` gives layer
    /// `l`'s `W^T` as gemm's B operand (the slice, its row and column strides).
    fn forward_layers<'c, 'w>(
        &self,
        x: &[f32],
        batch: usize,
        cache: &'c mut MlpCache,
        weights: impl Fn(usize) -> (&'w [f32], usize, usize),
    ) -> &'c [f32] {
        assert_eq!(
            x.len(),
            batch * self.input_dim(),
            "MLP input has the wrong length"
        );
        let nl = self.n_layers();
        let fits = cache.batch == batch
            && cache.acts.len() == nl + 1
            && cache
                .acts
                .iter()
                .zip(&self.sizes)
                .all(|(a, &s)| a.len() == s * batch);
        if !fits {
            cache.acts = self.sizes.iter().map(|&s| vec![0.0; s * batch]).collect();
            cache.batch = batch;
        }
        cache.acts[0].copy_from_slice(x);
        for l in 0..nl {
            let (din, dout) = (self.sizes[l], self.sizes[l + 1]);
            let (_, bo) = self.layer_offsets(l);
            let (w, rsw, csw) = weights(l);
            let b = &self.params[bo..bo + dout];
            let (head, tail) = cache.acts.split_at_mut(l + 1);
            let xin = &head[l];
            let y = &mut tail[0];
            // Y (batch x dout) = b + X (batch x din) * W^T (din x dout)
            gemm(
                batch,
                din,
                dout,
                xin,
                din,
                1,
                w,
                rsw,
                csw,
                Add::Bias(b),
                y,
                dout,
                1,
            );
            let a = self.act(l);
            if a != Activation::Identity {
                for v in y.iter_mut() {
                    *v = a.apply(*v);
                }
            }
        }
        cache.output()
    }

    /// Forward one input without keeping activations (`scratch` is reused between calls).
    pub fn forward1(&self, x: &[f32], out: &mut [f32], scratch: &mut MlpCache) {
        let y = self.forward(x, 1, scratch);
        out.copy_from_slice(y);
    }

    /// Backward pass for the last [`Mlp::forward`] in `cache`: given `dout = dL/dY`
    /// (`batch x out`), adds `dL/dparams` into `grad` (same layout as `params`) when given, and
    /// writes `dL/dX` (`batch x in`) into `dinput` when given.
    pub fn backward(
        &self,
        cache: &mut MlpCache,
        dout: &[f32],
        mut grad: Option<&mut [f32]>,
        dinput: Option<&mut [f32]>,
    ) {
        let batch = cache.batch;
        let nl = self.n_layers();
        assert_eq!(
            dout.len(),
            batch * self.output_dim(),
            "dL/dY has the wrong length"
        );
        if let Some(g) = grad.as_deref() {
            assert_eq!(
                g.len(),
                self.params.len(),
                "gradient buffer has the wrong length"
            );
        }
        let mut delta = std::mem::take(&mut cache.delta);
        let mut delta_prev = std::mem::take(&mut cache.delta_prev);
        delta.clear();
        delta.extend_from_slice(dout);
        let need_input = dinput.is_some();
        for l in (0..nl).rev() {
            let (din, dlo) = (self.sizes[l], self.sizes[l + 1]);
            let a = self.act(l);
            let y = &cache.acts[l + 1];
            if a != Activation::Identity {
                for (d, &yv) in delta.iter_mut().zip(y.iter()) {
                    *d *= a.deriv_from_output(yv);
                }
            }
            let (wo, bo) = self.layer_offsets(l);
            let xin = &cache.acts[l];
            if let Some(g) = grad.as_deref_mut() {
                // dW (dlo x din) += delta^T (dlo x batch) * X (batch x din)
                gemm(
                    dlo,
                    batch,
                    din,
                    &delta,
                    1,
                    dlo,
                    xin,
                    din,
                    1,
                    Add::Scaled(1.0),
                    &mut g[wo..bo],
                    din,
                    1,
                );
                let gb = &mut g[bo..bo + dlo];
                for r in 0..batch {
                    for (gv, d) in gb.iter_mut().zip(&delta[r * dlo..(r + 1) * dlo]) {
                        *gv += d;
                    }
                }
            }
            if l > 0 || need_input {
                // dX (batch x din) = delta (batch x dlo) * W (dlo x din)
                // Overwritten whole by the product (beta = 0 never reads it): no zeroing.
                delta_prev.resize(batch * din, 0.0);
                gemm(
                    batch,
                    dlo,
                    din,
                    &delta,
                    dlo,
                    1,
                    &self.params[wo..bo],
                    din,
                    1,
                    Add::Scaled(0.0),
                    &mut delta_prev,
                    din,
                    1,
                );
                std::mem::swap(&mut delta, &mut delta_prev);
            }
        }
        if let Some(di) = dinput {
            di.copy_from_slice(&delta);
        }
        cache.delta = delta;
        cache.delta_prev = delta_prev;
    }

    /// Polyak averaging toward `online`: `self = tau * online + (1 - tau) * self`.
    pub fn soft_update(&mut self, online: &Mlp, tau: f32) {
        assert_eq!(
            self.params.len(),
            online.params.len(),
            "soft update between different nets"
        );
        for (t, o) in self.params.iter_mut().zip(&online.params) {
            *t += tau * (o - *t);
        }
    }

    /// Whether every parameter is finite.
    pub fn is_finite(&self) -> bool {
        self.params.iter().all(|v| v.is_finite())
    }

    /// Check a deserialised network is consistent (parameter count matches the sizes).
    pub fn validate(&self) -> Result<(), String> {
        if self.sizes.len() < 2 || self.sizes.contains(&0) {
            return Err(format!("bad layer sizes {:?}", self.sizes));
        }
        let n: usize = self.sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
        if n != self.params.len() {
            return Err(format!(
                "sizes {:?} need {n} parameters, found {}",
                self.sizes,
                self.params.len()
            ));
        }
        if !self.is_finite() {
            return Err("non-finite parameter".into());
        }
        Ok(())
    }
}

/// Mean squared error `mean((y - t)^2)` over `y.len()` values; writes `dL/dy` into `grad`.
pub fn mse_loss(y: &[f32], target: &[f32], grad: &mut [f32]) -> f32 {
    assert_eq!(y.len(), target.len());
    let n = y.len() as f32;
    let mut loss = 0.0;
    for ((g, &a), &b) in grad.iter_mut().zip(y).zip(target) {
        let d = a - b;
        loss += d * d;
        *g = 2.0 * d / n;
    }
    loss / n
}

/// Importance-weighted mean squared error `sum_i w_i (y_i - t_i)^2 / n` and its gradient with
/// respect to `y` (prioritized replay's critic loss).
pub fn weighted_mse_loss(y: &[f32], target: &[f32], weights: &[f32], grad: &mut [f32]) -> f32 {
    assert_eq!(y.len(), target.len());
    assert_eq!(y.len(), weights.len());
    let n = y.len() as f32;
    let mut loss = 0.0;
    for (((g, &a), &b), &w) in grad.iter_mut().zip(y).zip(target).zip(weights) {
        let d = a - b;
        loss += w * d * d;
        *g = 2.0 * w * d / n;
    }
    loss / n
}

/// Scale `grad` so its L2 norm is at most `max_norm` (gradient-norm clipping, as PyTorch's
/// `clip_grad_norm_`); returns the norm before clipping. A non-finite norm leaves `grad` as it
/// is (the caller's NaN guard reports it).
pub fn clip_grad_norm(grad: &mut [f32], max_norm: f32) -> f32 {
    let norm = grad
        .iter()
        .map(|g| (*g as f64) * (*g as f64))
        .sum::<f64>()
        .sqrt() as f32;
    if norm.is_finite() && norm > max_norm && norm > 0.0 {
        let s = max_norm / (norm + 1e-6);
        for g in grad.iter_mut() {
            *g *= s;
        }
    }
    norm
}

#[cfg(test)]
mod clip_tests {
    #[test]
    fn clips_to_the_norm_and_reports_it() {
        let mut g = vec![3.0, 4.0];
        let n = super::clip_grad_norm(&mut g, 1.0);
        assert!((n - 5.0).abs() < 1e-6);
        assert!((g[0] - 0.6).abs() < 1e-5 && (g[1] - 0.8).abs() < 1e-5);
        let mut small = vec![0.1, 0.1];
        super::clip_grad_norm(&mut small, 1.0);
        assert_eq!(small, vec![0.1, 0.1]);
    }
}
