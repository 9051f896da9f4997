//! The ToM net's recurrent step, shared by both variants: the code's `RNN` module
//! (`perception.py:91, 96`), a GRU whose carried state is layer-normalised entering the step and
//! after it: `tom = GRU(x, LN(h))`, `h' = LN(tom)`, one step for a batch of pairs.

use crate::attention::{LayerNorm, NormCache};
use crate::rnn::{Gru, SeqCache, SeqGrads, SeqShape};

/// What [`forward`] keeps for [`backward_out`] and [`backward_in`].
#[derive(Clone, Debug, Default)]
pub struct NormGruCache {
    h_in: Vec<f32>,
    norm_in: NormCache,
    norm_out: NormCache,
    gru: SeqCache,
}

/// One step of `pairs` rows: `x` their inputs, `h` their carried states (advanced in place to
/// `LN(tom)`); the GRU's outputs `tom` are written into `tom`.
pub fn forward(
    gru: &Gru,
    norm: &LayerNorm,
    x: &[f32],
    h: &mut [f32],
    pairs: usize,
    c: &mut NormGruCache,
    tom: &mut Vec<f32>,
) {
    c.h_in.resize(pairs * gru.hidden, 0.0);
    norm.forward(h, &mut c.h_in, &mut c.norm_in);
    let out = gru.forward_seq(x, SeqShape::new(1, pairs), &c.h_in, None, &mut c.gru);
    tom.clear();
    tom.extend_from_slice(out);
    norm.forward(tom, h, &mut c.norm_out);
}

/// `dL/d tom` from `d_h` (`dL/d` the state carried out, `h' = LN(tom)`), written into `d_tom`;
/// the norm's gradients added into `g_norm`.
pub fn backward_out(
    norm: &LayerNorm,
    c: &NormGruCache,
    d_h: &[f32],
    g_norm: &mut LayerNorm,
    d_tom: &mut [f32],
) {
    norm.backward(&c.norm_out, d_h, &mut g_norm.gamma, &mut g_norm.beta, d_tom);
}

/// Through the GRU and the entering norm: from `d_tom` (every use of `tom` summed), the GRU's
/// and the norm's gradients added into `g_gru` and `g_norm`, and `d_h` replaced by `dL/d` the
/// state carried in.
pub fn backward_in(
    gru: &Gru,
    norm: &LayerNorm,
    c: &mut NormGruCache,
    d_tom: &[f32],
    g_gru: &mut Gru,
    g_norm: &mut LayerNorm,
    d_h: &mut [f32],
) {
    let mut d_hin = vec![0.0; d_tom.len()];
    gru.backward_seq(
        &mut c.gru,
        d_tom,
        None,
        None,
        SeqGrads {
            params: Some(&mut g_gru.params),
            inputs: None,
            state0: Some(&mut d_hin),
        },
    )
    .expect("one step never truncates");
    norm.backward(&c.norm_in, &d_hin, &mut g_norm.gamma, &mut g_norm.beta, d_h);
}
