//! The elementwise part of one time step, forward and backward, for a block of rows: what the
//! GRU and the LSTM do between the matrix products (`seq.rs` does the products).
//!
//! Each loop is compiled twice, for AVX2 (chosen at run time) and portably; both do the same
//! operations in the same order, so they give the same bits.

use super::act::{blocks, has_avx2, lane, sigmoid, tanh, LANES, V};
use super::Cell;

/// The GRU's gates, r, z, n.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GruCell;

/// The LSTM's gates, i, f, g, o.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LstmCell;

impl Cell for GruCell {
    const NAME: &'static str = "gru";
    const GATES: usize = 3;
    const STATE: usize = 1;
}

impl Cell for LstmCell {
    const NAME: &'static str = "lstm";
    const GATES: usize = 4;
    const STATE: usize = 2;
}

/// The per-step loops of a cell (public only so that [`Cell`] can require it; not callable
/// outside the crate).
pub trait Kernels {
    /// Whether the gradient of the hidden-side pre-activations equals the input side's (the
    /// LSTM's; the GRU's differs in its n block, `r *` the input side's).
    #[doc(hidden)]
    const SHARED_DGATES: bool;

    /// One step forward for `rows` rows. On entry `gates` (`rows x G*H`) holds the input side's
    /// pre-activations (`W_ih x + b_ih`) and `gh` the hidden side's (`W_hh h + b_hh`); on exit
    /// `gates` holds the activated gates, `aux` (`rows x H`) what the backward pass needs besides
    /// (GRU: `W_hn h + b_hn`; LSTM: `tanh(c')`) and `next` (`rows x S`) the new state, from the
    /// state `prev` entering the step.
    #[doc(hidden)]
    #[allow(clippy::too_many_arguments)]
    fn forward_rows(
        h: usize,
        rows: usize,
        gates: &mut [f32],
        gh: &[f32],
        prev: &[f32],
        aux: &mut [f32],
        next: &mut [f32],
    );

    /// One step backward. `carry` (`rows x S`) holds on entry the gradient with respect to the
    /// state leaving the step (without `d_out`, the output's own, `rows x H`); on exit, the part
    /// of the gradient with respect to `prev` that does not go through `W_hh` (the hidden part
    /// of the latter is added by the caller from `d_gh`). `d_gi` and `d_gh` (`rows x G*H`)
    /// receive the gradients of the input- and hidden-side pre-activations (`d_gh` is unused,
    /// and may be empty, when [`Kernels::SHARED_DGATES`]).
    #[doc(hidden)]
    #[allow(clippy::too_many_arguments)]
    fn backward_rows(
        h: usize,
        rows: usize,
        gates: &[f32],
        aux: &[f32],
        prev: &[f32],
        d_out: &[f32],
        carry: &mut [f32],
        d_gi: &mut [f32],
        d_gh: &mut [f32],
    );
}

/// Which build of a kernel body this is: each body is generic over it, so that the AVX2 build
/// and the portable one have their own copies of the closures inside (one closure shared by
/// both builds was compiled once, without AVX2, and called block by block).
trait Build {}
struct Wide;
struct Portable;
impl Build for Wide {}
impl Build for Portable {}

/// A kernel's portable body, its AVX2 build and the run-time choice between them.
macro_rules! dispatch {
    ($name:ident, $body:ident, ($($arg:ident: $ty:ty),*)) => {
        #[allow(clippy::too_many_arguments)]
        fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn wide($($arg: $ty),*) {
                    $body::<Wide>($($arg),*)
                }
                if has_avx2() {
                    // SAFETY: the CPU has AVX2.
                    return unsafe { wide($($arg),*) };
                }
            }
            $body::<Portable>($($arg),*)
        }
    };
}

impl Kernels for GruCell {
    const SHARED_DGATES: bool = false;
    dispatch!(forward_rows, gru_forward, (h: usize, rows: usize, gates: &mut [f32], gh: &[f32],
        prev: &[f32], aux: &mut [f32], next: &mut [f32]));
    dispatch!(backward_rows, gru_backward, (h: usize, rows: usize, gates: &[f32], aux: &[f32],
        prev: &[f32], d_out: &[f32], carry: &mut [f32], d_gi: &mut [f32], d_gh: &mut [f32]));
}

impl Kernels for LstmCell {
    const SHARED_DGATES: bool = true;
    dispatch!(forward_rows, lstm_forward, (h: usize, rows: usize, gates: &mut [f32], gh: &[f32],
        prev: &[f32], aux: &mut [f32], next: &mut [f32]));
    dispatch!(backward_rows, lstm_backward, (h: usize, rows: usize, gates: &[f32], aux: &[f32],
        prev: &[f32], d_out: &[f32], carry: &mut [f32], d_gi: &mut [f32], d_gh: &mut [f32]));
}

/// `a = σ(a + c)` on a block (generic over the build, as the bodies are, for its closure).
#[inline(always)]
fn sigmoid_of_sum<B: Build>([c]: [V; 1], [a]: [V; 1]) -> [V; 1] {
    [lane(|k| sigmoid(a[k] + c[k]))]
}

/// `r, z = σ(gi + gh)`, `n = tanh(gi_n + r * gh_n)`, `h' = n + z * (h - n)`.
#[inline(always)]
fn gru_forward<B: Build>(
    h: usize,
    rows: usize,
    gates: &mut [f32],
    gh: &[f32],
    prev: &[f32],
    aux: &mut [f32],
    next: &mut [f32],
) {
    let g = 3 * h;
    for b in 0..rows {
        let gt = &mut gates[b * g..b * g + g];
        let ght = &gh[b * g..b * g + g];
        let (rz, n) = gt.split_at_mut(2 * h);
        blocks(2 * h, [&ght[..2 * h]], [rz], sigmoid_of_sum::<B>);
        let (r, z) = rz.split_at(h);
        let hn = &mut aux[b * h..b * h + h];
        hn.copy_from_slice(&ght[2 * h..]);
        blocks(h, [r, hn], [n], |[r, c], [a]| {
            [lane(|k| tanh(a[k] + r[k] * c[k]))]
        });
        let hp = &prev[b * h..b * h + h];
        let out = &mut next[b * h..b * h + h];
        blocks(h, [n, z, hp], [out], |[n, z, p], _| {
            [lane(|k| n[k] + z[k] * (p[k] - n[k]))]
        });
    }
}

/// The GRU's step backward: with `dh` the gradient of `h'`,
/// `dn = dh (1 - z)`, `dz = dh (h - n)`, `dh_prev = dh z (+ W_hh^T d_gh)`; through the
/// nonlinearities `d a_n = dn (1 - n^2)`, `d a_r = d a_n (W_hn h + b_hn) r (1 - r)`,
/// `d a_z = dz z (1 - z)`; the hidden side's n block is `r d a_n`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gru_backward<B: Build>(
    h: usize,
    rows: usize,
    gates: &[f32],
    aux: &[f32],
    prev: &[f32],
    d_out: &[f32],
    carry: &mut [f32],
    d_gi: &mut [f32],
    d_gh: &mut [f32],
) {
    let g = 3 * h;
    for b in 0..rows {
        let gt = &gates[b * g..b * g + g];
        let (r, z, n) = (&gt[..h], &gt[h..2 * h], &gt[2 * h..]);
        let hn = &aux[b * h..b * h + h];
        let hp = &prev[b * h..b * h + h];
        let dy = &d_out[b * h..b * h + h];
        let dc = &mut carry[b * h..b * h + h];
        let (di_r, di) = d_gi[b * g..b * g + g].split_at_mut(h);
        let (di_z, di_n) = di.split_at_mut(h);
        let (dh_r, dh) = d_gh[b * g..b * g + g].split_at_mut(h);
        let (dh_z, dh_n) = dh.split_at_mut(h);
        let io = [dc, di_r, di_z, di_n, dh_r, dh_z, dh_n];
        blocks(
            h,
            [r, z, n, hn, hp, dy],
            io,
            |[r, z, n, hn, hp, dy], [dc, ..]| {
                let d = lane(|k| dc[k] + dy[k]);
                let dan = lane(|k| d[k] * (1.0 - z[k]) * (1.0 - n[k] * n[k]));
                let dar = lane(|k| dan[k] * hn[k] * (r[k] * (1.0 - r[k])));
                let daz = lane(|k| d[k] * (hp[k] - n[k]) * (z[k] * (1.0 - z[k])));
                let dhn = lane(|k| dan[k] * r[k]);
                [lane(|k| d[k] * z[k]), dar, daz, dan, dar, daz, dhn]
            },
        );
    }
}

/// `i, f, o = σ(gi + gh)`, `g = tanh(gi + gh)`, `c' = f c + i g`, `h' = o tanh(c')`.
#[inline(always)]
fn lstm_forward<B: Build>(
    h: usize,
    rows: usize,
    gates: &mut [f32],
    gh: &[f32],
    prev: &[f32],
    aux: &mut [f32],
    next: &mut [f32],
) {
    let (g, s) = (4 * h, 2 * h);
    for b in 0..rows {
        let gt = &mut gates[b * g..b * g + g];
        let ght = &gh[b * g..b * g + g];
        let (ifg, o) = gt.split_at_mut(3 * h);
        let (if_, gg) = ifg.split_at_mut(2 * h);
        blocks(2 * h, [&ght[..2 * h]], [if_], sigmoid_of_sum::<B>);
        blocks(h, [&ght[2 * h..3 * h]], [gg], |[c], [a]| {
            [lane(|k| tanh(a[k] + c[k]))]
        });
        blocks(h, [&ght[3 * h..]], [o], sigmoid_of_sum::<B>);
        let (i, f) = if_.split_at(h);
        let cp = &prev[b * s + h..b * s + s];
        let (nh, nc) = next[b * s..b * s + s].split_at_mut(h);
        let tc = &mut aux[b * h..b * h + h];
        blocks(
            h,
            [i, f, gg, o, cp],
            [nh, nc, tc],
            |[i, f, gg, o, cp], _| {
                let c = lane(|k| f[k] * cp[k] + i[k] * gg[k]);
                let t = lane(|k| tanh(c[k]));
                [lane(|k| o[k] * t[k]), c, t]
            },
        );
    }
}

/// The LSTM's step backward: with `dh`, `dc` the gradients of `h'` and `c'` (from later
/// steps), `do = dh tanh(c')`, `dc += dh o (1 - tanh(c')^2)`, `di = dc g`, `df = dc c`,
/// `dg = dc i`, `dc_prev = dc f` (and `dh_prev = W_hh^T d_g`, added by the caller), each gate's
/// through its nonlinearity.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn lstm_backward<B: Build>(
    h: usize,
    rows: usize,
    gates: &[f32],
    aux: &[f32],
    prev: &[f32],
    d_out: &[f32],
    carry: &mut [f32],
    d_gi: &mut [f32],
    _d_gh: &mut [f32],
) {
    let (g, s) = (4 * h, 2 * h);
    for b in 0..rows {
        let gt = &gates[b * g..b * g + g];
        let (i, f, gg, o) = (&gt[..h], &gt[h..2 * h], &gt[2 * h..3 * h], &gt[3 * h..]);
        let tc = &aux[b * h..b * h + h];
        let cp = &prev[b * s + h..b * s + s];
        let dy = &d_out[b * h..b * h + h];
        let (ch, cc) = carry[b * s..b * s + s].split_at_mut(h);
        let (d_i, d) = d_gi[b * g..b * g + g].split_at_mut(h);
        let (d_f, d) = d.split_at_mut(h);
        let (d_g, d_o) = d.split_at_mut(h);
        let ins = [i, f, gg, o, tc, cp, dy];
        let io = [ch, cc, d_i, d_f, d_g, d_o];
        blocks(h, ins, io, |[i, f, gg, o, t, cp, dy], [ch, cc, ..]| {
            let dh = lane(|k| ch[k] + dy[k]);
            let dc = lane(|k| cc[k] + dh[k] * o[k] * (1.0 - t[k] * t[k]));
            [
                [0.0; LANES],
                lane(|k| dc[k] * f[k]),
                lane(|k| dc[k] * gg[k] * (i[k] * (1.0 - i[k]))),
                lane(|k| dc[k] * cp[k] * (f[k] * (1.0 - f[k]))),
                lane(|k| dc[k] * i[k] * (1.0 - gg[k] * gg[k])),
                lane(|k| dh[k] * t[k] * (o[k] * (1.0 - o[k]))),
            ]
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn rand_vec(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
        (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect()
    }

    /// The dispatched loops (AVX2 here) give the portable bodies' bits.
    #[test]
    fn the_vector_builds_give_the_portable_bits() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (h, rows) = (19, 5);
        for cell in 0..2 {
            let (g, s) = if cell == 0 {
                (3 * h, h)
            } else {
                (4 * h, 2 * h)
            };
            let gates = rand_vec(&mut rng, rows * g);
            let gh = rand_vec(&mut rng, rows * g);
            let prev = rand_vec(&mut rng, rows * s);
            let dy = rand_vec(&mut rng, rows * h);
            let carry = rand_vec(&mut rng, rows * s);
            let run = |portable: bool| {
                let (mut gt, mut aux, mut next) =
                    (gates.clone(), vec![0.0; rows * h], prev.clone());
                let (mut c, mut dgi, mut dgh) =
                    (carry.clone(), vec![0.0; rows * g], vec![0.0; rows * g]);
                match (cell, portable) {
                    (0, true) => {
                        gru_forward::<Portable>(h, rows, &mut gt, &gh, &prev, &mut aux, &mut next)
                    }
                    (0, false) => {
                        GruCell::forward_rows(h, rows, &mut gt, &gh, &prev, &mut aux, &mut next)
                    }
                    (_, true) => {
                        lstm_forward::<Portable>(h, rows, &mut gt, &gh, &prev, &mut aux, &mut next)
                    }
                    (_, false) => {
                        LstmCell::forward_rows(h, rows, &mut gt, &gh, &prev, &mut aux, &mut next)
                    }
                }
                match (cell, portable) {
                    (0, true) => gru_backward::<Portable>(
                        h, rows, &gt, &aux, &prev, &dy, &mut c, &mut dgi, &mut dgh,
                    ),
                    (0, false) => GruCell::backward_rows(
                        h, rows, &gt, &aux, &prev, &dy, &mut c, &mut dgi, &mut dgh,
                    ),
                    (_, true) => lstm_backward::<Portable>(
                        h, rows, &gt, &aux, &prev, &dy, &mut c, &mut dgi, &mut dgh,
                    ),
                    (_, false) => LstmCell::backward_rows(
                        h, rows, &gt, &aux, &prev, &dy, &mut c, &mut dgi, &mut dgh,
                    ),
                }
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                [
                    bits(&gt),
                    bits(&aux),
                    bits(&next),
                    bits(&c),
                    bits(&dgi),
                    bits(&dgh),
                ]
            };
            assert_eq!(run(true), run(false), "cell {cell}");
        }
    }
}
