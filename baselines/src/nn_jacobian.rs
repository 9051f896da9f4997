//! The squared norms of an MLP's input-Jacobian rows, `q_{r,d} = sum_{j in cols} (d y_{r,d} /
//! d x_{r,j})^2`, and the exact gradient with respect to the input of
//! `sum_r [ sum_o dout_{r,o} y_{r,o} + sum_d w_{r,d} q_{r,d} ]` (second derivatives through the
//! network, by reverse mode over the backward pass that gives the Jacobian: "double backprop").
//!
//! This is what the errors-in-variables likelihood of character inference needs: the variance of
//! action `d` given a noisy observation is `sigma^2 + s^2 q_d` with `cols` the observation's
//! inputs, and its gradient with respect to the character inputs must include how `q_d` moves
//! with the character.
//!
//! With `z_i = W_i a_i + b_i`, `a_{i+1} = phi_i(z_i)` (layer `i` of `L`), the Jacobian row of
//! output `d` is the backward pass from `e_d`: `delta_{L-1} = phi'_{L-1} * e_d`,
//! `g_i = W_i^T delta_i`, `delta_{i-1} = phi'_{i-1} * g_i`, and `J_d = g_0`. Reversing it, from
//! `gbar_0 = 2 w J_d` (on `cols`, 0 elsewhere): `dbar_i = W_i gbar_i`, then
//! `zbar_i += phi''_i * u_i * dbar_i` (`u_i = g_{i+1}`, or `e_d` at the output layer) and
//! `gbar_{i+1} = phi'_i * dbar_i`; the `zbar_i` are injected into the ordinary backward pass of
//! the forward graph. `phi''` is 0 for ReLU and the identity (their almost-everywhere derivative:
//! a ReLU network's Jacobian is piecewise constant, so inside one activation pattern only the
//! tanh layers move it) and `-2 y (1 - y^2)` for tanh. Every product goes through the crate's
//! `gemm`, so the result of a row does not depend on the batch or the thread.

use std::ops::Range;

use crate::gemm::{gemm, Add};
use crate::nn::{Mlp, MlpCache};

/// Buffers of [`Mlp::jacobian_sq_norms`] kept for [`Mlp::jacobian_backward`]; reuse one per
/// network and batch size.
#[derive(Clone, Debug, Default)]
pub struct JacobianCache {
    batch: usize,
    outputs: Range<usize>,
    cols: Range<usize>,
    /// Per differentiated output, per layer `i`: `g_i = W_i^T delta_i` (`batch x sizes[i]`);
    /// `g[d][0]` is the Jacobian row over all inputs.
    g: Vec<Vec<Vec<f32>>>,
    /// Per layer: the injected `zbar_i` (`batch x sizes[i + 1]`).
    zbar: Vec<Vec<f32>>,
    a: Vec<f32>,
    b: Vec<f32>,
}

/// `C (batch x n) = A (batch x k) W (k x n)`, `W` row-major `k x n` (the layer's `out x in`).
fn times_w(batch: usize, k: usize, n: usize, a: &[f32], w: &[f32], c: &mut Vec<f32>) {
    c.resize(batch * n, 0.0);
    gemm(batch, k, n, a, k, 1, w, n, 1, Add::Scaled(0.0), c, n, 1);
}

/// `C (batch x n) = A (batch x k) W^T`, `W` row-major `n x k`.
fn times_wt(batch: usize, k: usize, n: usize, a: &[f32], w: &[f32], c: &mut Vec<f32>) {
    c.resize(batch * n, 0.0);
    gemm(batch, k, n, a, k, 1, w, 1, k, Add::Scaled(0.0), c, n, 1);
}

impl Mlp {
    /// For the last [`Mlp::forward`] in `cache`: `q[r * n + (d - outputs.start)]` the squared
    /// norm of the gradient of output `d` of row `r` over the input columns `cols`
    /// (`n = outputs.len()`), keeping in `jc` what [`Mlp::jacobian_backward`] needs.
    pub fn jacobian_sq_norms(
        &self,
        cache: &MlpCache,
        outputs: Range<usize>,
        cols: Range<usize>,
        jc: &mut JacobianCache,
        q: &mut [f32],
    ) {
        let batch = cache.batch;
        let nl = self.n_layers();
        let m = self.output_dim();
        let nd = outputs.len();
        assert!(outputs.end <= m, "jacobian: output range past the outputs");
        assert!(
            cols.end <= self.input_dim(),
            "jacobian: column range past the inputs"
        );
        assert_eq!(q.len(), batch * nd, "jacobian: q has the wrong length");
        assert_eq!(
            cache.acts.len(),
            nl + 1,
            "jacobian: no forward pass in the cache"
        );
        jc.batch = batch;
        jc.outputs = outputs.clone();
        jc.cols = cols.clone();
        jc.g.resize_with(nd, Vec::new);
        let mut delta = std::mem::take(&mut jc.a);
        for (di, d) in outputs.enumerate() {
            let g = &mut jc.g[di];
            g.resize_with(nl, Vec::new);
            let y = &cache.acts[nl];
            delta.clear();
            delta.resize(batch * m, 0.0);
            let out_act = self.act(nl - 1);
            for r in 0..batch {
                delta[r * m + d] = out_act.deriv_from_output(y[r * m + d]);
            }
            for i in (0..nl).rev() {
                let (din, dlo) = (self.sizes[i], self.sizes[i + 1]);
                let (wo, bo) = self.layer_offsets(i);
                times_w(batch, dlo, din, &delta, &self.params[wo..bo], &mut g[i]);
                if i > 0 {
                    let a = self.act(i - 1);
                    let yi = &cache.acts[i];
                    delta.clear();
                    delta.extend(
                        g[i].iter()
                            .zip(yi)
                            .map(|(gv, &yv)| gv * a.deriv_from_output(yv)),
                    );
                }
            }
            let g0 = &g[0];
            let din = self.sizes[0];
            for r in 0..batch {
                q[r * nd + di] = g0[r * din + cols.start..r * din + cols.end]
                    .iter()
                    .map(|v| v * v)
                    .sum();
            }
        }
        jc.a = delta;
    }

    /// After [`Mlp::jacobian_sq_norms`] on the same `cache`: writes into `dinput`
    /// (`batch x in`) the gradient with respect to the input of
    /// `sum_r [ sum_o dout[r, o] y[r, o] + sum_d w[r, d] q[r, d] ]`, `dout` (`batch x out`) the
    /// weights of the outputs, `w` (`batch x outputs.len()`) those of the squared norms.
    pub fn jacobian_backward(
        &self,
        cache: &MlpCache,
        jc: &mut JacobianCache,
        dout: &[f32],
        w: &[f32],
        dinput: &mut [f32],
    ) {
        let batch = cache.batch;
        let nl = self.n_layers();
        let m = self.output_dim();
        let nd = jc.outputs.len();
        assert_eq!(
            jc.batch, batch,
            "jacobian_backward: run jacobian_sq_norms first"
        );
        assert_eq!(
            dout.len(),
            batch * m,
            "jacobian_backward: dout has the wrong length"
        );
        assert_eq!(
            w.len(),
            batch * nd,
            "jacobian_backward: w has the wrong length"
        );
        assert_eq!(
            dinput.len(),
            batch * self.input_dim(),
            "jacobian_backward: dinput has the wrong length"
        );
        jc.zbar.resize_with(nl, Vec::new);
        for i in 0..nl {
            jc.zbar[i].clear();
            jc.zbar[i].resize(batch * self.sizes[i + 1], 0.0);
        }
        // The last layer whose activation has a second derivative: past it nothing is injected.
        let last_curved = (0..nl).rev().find(|&i| {
            !matches!(
                self.act(i),
                crate::nn::Activation::Relu | crate::nn::Activation::Identity
            )
        });
        let mut gbar = std::mem::take(&mut jc.a);
        let mut dbar = std::mem::take(&mut jc.b);
        if let Some(last) = last_curved {
            let din = self.sizes[0];
            for (di, d) in jc.outputs.clone().enumerate() {
                let g = &jc.g[di];
                gbar.clear();
                gbar.resize(batch * din, 0.0);
                for r in 0..batch {
                    let wr = 2.0 * w[r * nd + di];
                    for j in jc.cols.clone() {
                        gbar[r * din + j] = wr * g[0][r * din + j];
                    }
                }
                for i in 0..=last {
                    let (k, n) = (self.sizes[i], self.sizes[i + 1]);
                    let (wo, bo) = self.layer_offsets(i);
                    times_wt(batch, k, n, &gbar, &self.params[wo..bo], &mut dbar);
                    let a = self.act(i);
                    let y = &cache.acts[i + 1];
                    let zb = &mut jc.zbar[i];
                    if i + 1 < nl {
                        let u = &g[i + 1];
                        for e in 0..batch * n {
                            zb[e] += a.second_deriv_from_output(y[e]) * u[e] * dbar[e];
                        }
                        gbar.clear();
                        gbar.extend(
                            dbar.iter()
                                .zip(y)
                                .map(|(db, &yv)| db * a.deriv_from_output(yv)),
                        );
                    } else {
                        for r in 0..batch {
                            let e = r * m + d;
                            zb[e] += a.second_deriv_from_output(y[e]) * dbar[e];
                        }
                    }
                }
            }
        }
        // The ordinary backward pass of the forward graph, with the injections.
        let out_act = self.act(nl - 1);
        {
            let y = &cache.acts[nl];
            let zb = &mut jc.zbar[nl - 1];
            for e in 0..batch * m {
                zb[e] += out_act.deriv_from_output(y[e]) * dout[e];
            }
        }
        for i in (0..nl).rev() {
            let (din, dlo) = (self.sizes[i], self.sizes[i + 1]);
            let (wo, bo) = self.layer_offsets(i);
            times_w(
                batch,
                dlo,
                din,
                &jc.zbar[i],
                &self.params[wo..bo],
                &mut gbar,
            );
            if i > 0 {
                let a = self.act(i - 1);
                let y = &cache.acts[i];
                let zb = &mut jc.zbar[i - 1];
                for e in 0..batch * din {
                    zb[e] += a.deriv_from_output(y[e]) * gbar[e];
                }
            } else {
                dinput.copy_from_slice(&gbar);
            }
        }
        jc.a = gbar;
        jc.b = dbar;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Activation;

    /// sum_r [dout . y + w . q] at input `x`, in f64 over rows.
    fn objective(
        net: &Mlp,
        x: &[f32],
        batch: usize,
        outs: Range<usize>,
        cols: Range<usize>,
        dout: &[f32],
        w: &[f32],
    ) -> f64 {
        let mut cache = MlpCache::default();
        let y = net.forward(x, batch, &mut cache).to_vec();
        let mut jc = JacobianCache::default();
        let mut q = vec![0.0; batch * outs.len()];
        net.jacobian_sq_norms(&cache, outs, cols, &mut jc, &mut q);
        let a: f64 = y
            .iter()
            .zip(dout)
            .map(|(a, b)| (*a as f64) * (*b as f64))
            .sum();
        let b: f64 = q
            .iter()
            .zip(w)
            .map(|(a, b)| (*a as f64) * (*b as f64))
            .sum();
        a + b
    }

    /// The squared norms against a finite-difference Jacobian, and the gradient of the weighted
    /// sum against central differences, on smooth (tanh) and ReLU networks.
    #[test]
    fn jacobian_norms_and_their_gradient_match_finite_differences() {
        let batch = 5;
        for (hidden, seed) in [
            (Activation::Tanh, 1u64),
            (Activation::Tanh, 2),
            (Activation::Relu, 3),
            (Activation::Relu, 4),
        ] {
            let net = Mlp::new(&[6, 9, 7, 3], hidden, Activation::Tanh, seed);
            let mut x = vec![0.0f32; batch * 6];
            for (i, v) in x.iter_mut().enumerate() {
                *v = ((i as f32 * 0.731 + seed as f32).sin()) * 1.3;
            }
            let (outs, cols) = (1..3, 0..4);
            let dout: Vec<f32> = (0..batch * 3).map(|i| ((i as f32) * 0.37).cos()).collect();
            let w: Vec<f32> = (0..batch * 2)
                .map(|i| 0.5 + ((i as f32) * 0.91).sin())
                .collect();
            let mut cache = MlpCache::default();
            net.forward(&x, batch, &mut cache);
            let mut jc = JacobianCache::default();
            let mut q = vec![0.0; batch * 2];
            net.jacobian_sq_norms(&cache, outs.clone(), cols.clone(), &mut jc, &mut q);
            // q against finite differences of the outputs.
            let eps = 1e-3f32;
            for r in 0..batch {
                for (di, d) in outs.clone().enumerate() {
                    let mut fd = 0.0f64;
                    for j in cols.clone() {
                        let mut xp = x.clone();
                        let mut xm = x.clone();
                        xp[r * 6 + j] += eps;
                        xm[r * 6 + j] -= eps;
                        let yp = net.forward(&xp, batch, &mut MlpCache::default())[r * 3 + d];
                        let ym = net.forward(&xm, batch, &mut MlpCache::default())[r * 3 + d];
                        let dj = (yp - ym) as f64 / (2.0 * eps as f64);
                        fd += dj * dj;
                    }
                    let got = q[r * 2 + di] as f64;
                    assert!(
                        (got - fd).abs() <= 1e-3 + 1e-2 * fd.abs(),
                        "{hidden:?} q[{r},{d}] {got} vs {fd}"
                    );
                }
            }
            let mut dx = vec![0.0; batch * 6];
            net.jacobian_backward(&cache, &mut jc, &dout, &w, &mut dx);
            let mut checked = 0;
            for e in 0..batch * 6 {
                let mut xp = x.clone();
                let mut xm = x.clone();
                xp[e] += eps;
                xm[e] -= eps;
                // A ReLU kink between the two points makes q jump: compare only where the
                // activation pattern is the same at both.
                let pattern = |x: &[f32]| {
                    let mut c = MlpCache::default();
                    net.forward(x, batch, &mut c);
                    (1..net.n_layers())
                        .flat_map(|l| {
                            c.activations(l)
                                .iter()
                                .map(|v| *v > 0.0)
                                .collect::<Vec<_>>()
                        })
                        .collect::<Vec<_>>()
                };
                if hidden == Activation::Relu && pattern(&xp) != pattern(&xm) {
                    continue;
                }
                let fp = objective(&net, &xp, batch, outs.clone(), cols.clone(), &dout, &w);
                let fm = objective(&net, &xm, batch, outs.clone(), cols.clone(), &dout, &w);
                let fd = (fp - fm) / (2.0 * eps as f64);
                let got = dx[e] as f64;
                assert!(
                    (got - fd).abs() <= 2e-3 + 1e-2 * fd.abs(),
                    "{hidden:?} seed {seed} dx[{e}] {got} vs {fd}"
                );
                checked += 1;
            }
            assert!(
                checked >= batch * 6 - 3,
                "{hidden:?}: only {checked} of {} inputs checked",
                batch * 6
            );
        }
    }

    /// With zero weights on the norms the pass is the ordinary input gradient.
    #[test]
    fn zero_weights_give_the_input_gradient() {
        let net = Mlp::new(&[4, 8, 2], Activation::Relu, Activation::Tanh, 7);
        let x: Vec<f32> = (0..12).map(|i| (i as f32 * 0.3).sin()).collect();
        let dout: Vec<f32> = (0..6).map(|i| (i as f32 * 0.7).cos()).collect();
        let mut cache = MlpCache::default();
        net.forward(&x, 3, &mut cache);
        let mut plain = vec![0.0; 12];
        net.backward(&mut cache, &dout, None, Some(&mut plain));
        let mut jc = JacobianCache::default();
        let mut q = vec![0.0; 6];
        net.jacobian_sq_norms(&cache, 0..2, 0..2, &mut jc, &mut q);
        let mut dx = vec![0.0; 12];
        net.jacobian_backward(&cache, &mut jc, &dout, &[0.0; 6], &mut dx);
        for (a, b) in plain.iter().zip(&dx) {
            assert!((a - b).abs() <= 1e-6 * (1.0 + a.abs()), "{a} vs {b}");
        }
    }
}
