//! An independent f64 implementation of the GRU and LSTM steps (PyTorch's equations, written
//! the plain way: one gate row at a time), a random problem (layer, inputs, starts, a linear
//! loss) and the Rust layer's loss and gradients on it, for the recurrent tests.
#![allow(dead_code)]

use eftb_baselines::rnn::{Cell, Recurrent, SeqCache, SeqGrads, SeqShape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn sig(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// One row's step in f64: the new state (`h`, or `[h, c]`) from `state` and input `x`, with the
/// parameters `p` in the layer's layout.
pub fn ref_step(cell: &str, i_n: usize, h: usize, p: &[f64], x: &[f64], state: &[f64]) -> Vec<f64> {
    let g = if cell == "gru" { 3 * h } else { 4 * h };
    let (w_ih, rest) = p.split_at(g * i_n);
    let (w_hh, rest) = rest.split_at(g * h);
    let (b_ih, b_hh) = rest.split_at(g);
    let hp = &state[..h];
    let gi: Vec<f64> = (0..g)
        .map(|q| b_ih[q] + (0..i_n).map(|k| w_ih[q * i_n + k] * x[k]).sum::<f64>())
        .collect();
    let gh: Vec<f64> = (0..g)
        .map(|q| b_hh[q] + (0..h).map(|k| w_hh[q * h + k] * hp[k]).sum::<f64>())
        .collect();
    if cell == "gru" {
        (0..h)
            .map(|j| {
                let r = sig(gi[j] + gh[j]);
                let z = sig(gi[h + j] + gh[h + j]);
                let n = (gi[2 * h + j] + r * gh[2 * h + j]).tanh();
                (1.0 - z) * n + z * hp[j]
            })
            .collect()
    } else {
        let cp = &state[h..];
        let a: Vec<f64> = gi.iter().zip(&gh).map(|(u, v)| u + v).collect();
        let c: Vec<f64> = (0..h)
            .map(|j| sig(a[h + j]) * cp[j] + sig(a[j]) * a[2 * h + j].tanh())
            .collect();
        let hv: Vec<f64> = (0..h).map(|j| sig(a[3 * h + j]) * c[j].tanh()).collect();
        hv.into_iter().chain(c).collect()
    }
}

/// A layer, a batch of sequences, optional starts and the linear loss
/// `L = sum(out * w_out) + sum(last * w_last)`.
#[derive(Clone, Debug)]
pub struct Case {
    pub cell: &'static str,
    pub i: usize,
    pub h: usize,
    pub t: usize,
    pub b: usize,
    pub params: Vec<f32>,
    pub x: Vec<f32>,
    pub state0: Vec<f32>,
    pub starts: Option<Vec<bool>>,
    pub w_out: Vec<f32>,
    pub w_last: Vec<f32>,
}

/// The Rust layer's loss and every gradient.
pub struct Grads {
    pub loss: f64,
    pub out: Vec<f32>,
    pub params: Vec<f32>,
    pub x: Vec<f32>,
    pub state0: Vec<f32>,
}

fn rand_vec(rng: &mut ChaCha8Rng, n: usize, lim: f32) -> Vec<f32> {
    (0..n).map(|_| rng.gen_range(-lim..lim)).collect()
}

impl Case {
    /// A random case; `starts_at`: rows `0, 2, 4, ...` start an episode at that step (and row 1
    /// at step 0). The weights are twice PyTorch's initial range, so that gates saturate
    /// somewhat.
    pub fn new<C: Cell>(
        i: usize,
        h: usize,
        t: usize,
        b: usize,
        seed: u64,
        starts_at: Option<usize>,
    ) -> Self {
        let layer = Recurrent::<C>::new(i, h, seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed + 1000);
        let s = C::STATE * h;
        let starts = starts_at.map(|k| {
            (0..t * b)
                .map(|r| {
                    let (tt, bb) = (r / b, r % b);
                    (tt == k && bb % 2 == 0) || (tt == 0 && bb == 1)
                })
                .collect()
        });
        Self {
            cell: C::NAME,
            i,
            h,
            t,
            b,
            params: layer.params.iter().map(|v| 2.0 * v).collect(),
            x: rand_vec(&mut rng, t * b * i, 1.5),
            state0: rand_vec(&mut rng, b * s, 0.8),
            starts,
            w_out: rand_vec(&mut rng, t * b * h, 1.0),
            w_last: rand_vec(&mut rng, b * s, 1.0),
        }
    }

    pub fn s(&self) -> usize {
        if self.cell == "gru" {
            self.h
        } else {
            2 * self.h
        }
    }

    fn start(&self, t: usize, b: usize) -> bool {
        self.starts.as_ref().is_some_and(|s| s[t * self.b + b])
    }

    /// The f64 reference over steps `t0..t1` from `entry` (`B x S`, the state entering `t0`,
    /// before that step's starts): the loss terms of those steps (and of the final state if
    /// `t1 == T`), the outputs and the state after `t1 - 1`.
    pub fn reference(
        &self,
        p: &[f64],
        x: &[f64],
        entry: &[f64],
        t0: usize,
        t1: usize,
    ) -> (f64, Vec<f64>, Vec<f64>) {
        let (s, h, i_n) = (self.s(), self.h, self.i);
        let mut state = entry.to_vec();
        let mut loss = 0.0;
        let mut outs = Vec::new();
        for t in t0..t1 {
            for b in 0..self.b {
                let row = &mut state[b * s..(b + 1) * s];
                if self.start(t, b) {
                    row.fill(0.0);
                }
                let xr = &x[(t * self.b + b) * i_n..][..i_n];
                let next = ref_step(self.cell, i_n, h, p, xr, row);
                row.copy_from_slice(&next);
                let w = &self.w_out[(t * self.b + b) * h..][..h];
                for (v, wv) in next[..h].iter().zip(w) {
                    loss += v * *wv as f64;
                    outs.push(*v);
                }
            }
        }
        if t1 == self.t {
            loss += state
                .iter()
                .zip(&self.w_last)
                .map(|(a, w)| a * *w as f64)
                .sum::<f64>();
        }
        (loss, outs, state)
    }

    /// The reference's whole-sequence loss at the case's own values.
    pub fn reference_loss(&self) -> f64 {
        let (p, x, s0) = (to64(&self.params), to64(&self.x), to64(&self.state0));
        self.reference(&p, &x, &s0, 0, self.t).0
    }

    /// The Rust layer's loss (summed in f64) and gradients, truncated at `bptt`.
    pub fn rust<C: Cell>(&self, bptt: Option<usize>) -> Grads {
        let layer = Recurrent::<C>::from_params(self.i, self.h, self.params.clone());
        let mut cache = SeqCache::default();
        let shape = SeqShape::new(self.t, self.b);
        let out = layer
            .forward_seq(
                &self.x,
                shape,
                &self.state0,
                self.starts.as_deref(),
                &mut cache,
            )
            .to_vec();
        let loss = dot(&out, &self.w_out) + dot(cache.last_state(), &self.w_last);
        let mut g = Grads {
            loss,
            out,
            params: vec![0.0; layer.n_params()],
            x: vec![0.0; self.x.len()],
            state0: vec![0.0; self.state0.len()],
        };
        layer
            .backward_seq(
                &mut cache,
                &self.w_out,
                Some(&self.w_last),
                bptt,
                SeqGrads {
                    params: Some(&mut g.params),
                    inputs: Some(&mut g.x),
                    state0: Some(&mut g.state0),
                },
            )
            .expect("bptt in range");
        g
    }

    /// The Rust layer's loss alone (for finite differences of the f32 forward).
    pub fn rust_loss<C: Cell>(&self) -> f64 {
        let layer = Recurrent::<C>::from_params(self.i, self.h, self.params.clone());
        let mut cache = SeqCache::default();
        let out = layer
            .forward_seq(
                &self.x,
                SeqShape::new(self.t, self.b),
                &self.state0,
                self.starts.as_deref(),
                &mut cache,
            )
            .to_vec();
        dot(&out, &self.w_out) + dot(cache.last_state(), &self.w_last)
    }
}

pub fn to64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&a| a as f64).collect()
}

pub fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
}
