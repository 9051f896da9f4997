//! The gate activations, `sigmoid` and `tanh`, as plain f32 arithmetic that the compiler turns
//! into vector code (the C library's `expf` and `tanhf` are calls, one element at a time, and
//! took most of a GRU step's time).
//!
//! Both are built on one `exp`: Cody-Waite range reduction `x = n ln 2 + r` with `|r| <= ln 2 / 2`,
//! the Taylor polynomial of degree 7 for `e^r` (its truncation error, `r^8 / 8!`, is 5e-9, under
//! a tenth of f32's epsilon), scaled by `2^n` through the exponent bits. `tanh` uses its own
//! odd Taylor polynomial below `|x| = 0.4` (where `1 - e^(-2|x|)` would cancel) and
//! `(1 - e) / (1 + e)`, `e = e^(-2|x|)`, above. Measured against f64 (the tests below) both are
//! within 3 units in the last place (2.5 and 2.0
//! measured).
//!
//! Only additions, multiplications, divisions and comparisons, each rounded once (no fused
//! multiply-add), so the AVX2 build of a loop, chosen at run time, and the portable one give the
//! same bits. NaN stays NaN; infinities saturate.

/// `ln 2` split in two: a high part with few mantissa bits (so `n * LN2_HI` is exact for the
/// `|n| <= 128` here) and the rest.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
const LOG2_E: f32 = std::f32::consts::LOG2_E;
/// `1.5 * 2^23`: adding it rounds a float of magnitude below `2^22` to an integer, which the low
/// mantissa bits of the sum then hold.
const ROUNDER: f32 = 12_582_912.0;

/// `e^x` for `x` in `[-87, 87]` (the caller clamps), where `2^n` stays a normal float.
#[inline(always)]
fn exp_clamped(x: f32) -> f32 {
    let t = x * LOG2_E + ROUNDER;
    let n = t - ROUNDER;
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    let ni = (t.to_bits() as i32).wrapping_sub(ROUNDER.to_bits() as i32);
    let scale = f32::from_bits((ni.wrapping_add(127) as u32) << 23);
    p * scale
}

/// `1 / (1 + e^-x)`.
#[inline(always)]
pub(crate) fn sigmoid(x: f32) -> f32 {
    // sigmoid(80) is 1 and sigmoid(-80) 2e-35 in f32: nothing is lost by the clamp.
    1.0 / (1.0 + exp_clamped(-x.clamp(-80.0, 80.0)))
}

/// `tanh(x)`.
#[inline(always)]
pub(crate) fn tanh(x: f32) -> f32 {
    let ax = x.abs();
    // The odd Taylor series, to x^13: the first omitted term is under 1e-8 of tanh at 0.4.
    let s = ax * ax;
    let small = ax
        * (1.0
            + s * (-1.0 / 3.0
                + s * (2.0 / 15.0
                    + s * (-17.0 / 315.0
                        + s * (62.0 / 2835.0
                            + s * (-1382.0 / 155_925.0 + s * (21_844.0 / 6_081_075.0)))))));
    // tanh(10) is 1 in f32.
    let e = exp_clamped(-2.0 * ax.min(10.0));
    let large = (1.0 - e) / (1.0 + e);
    let v = if ax < 0.4 { small } else { large };
    // `min` turns a NaN into 10, so `large` is finite for it: give the NaN back.
    if x.is_nan() {
        x
    } else {
        v.copysign(x)
    }
}

/// Lanes of one block: eight f32, one AVX register.
pub(crate) const LANES: usize = 8;
/// One block of lanes.
pub(crate) type V = [f32; LANES];

/// Lane by lane: `[f(0), ..., f(7)]`.
#[inline(always)]
pub(crate) fn lane(f: impl FnMut(usize) -> f32) -> V {
    std::array::from_fn(f)
}

/// `f` over the first `n` elements of some slices, a block of [`LANES`] at a time: `f` gets one
/// block of each of `ins` and of the current values of `io`, and returns the new values of
/// `io`'s block. The last, partial block is padded with zeros (its extra lanes are dropped).
///
/// Each block is loaded whole before anything is stored, so a block is straight-line code that
/// the compiler puts in vector registers without proving the slices apart (the loop vectoriser
/// checks that at run time, and its checks, hoisted over a loop of rows whose slices share a
/// buffer, sent the GRU's loops down their scalar path: four times slower). `f` is called from
/// one place, so that it is inlined.
#[inline(always)]
pub(crate) fn blocks<const K: usize, const M: usize>(
    n: usize,
    ins: [&[f32]; K],
    mut io: [&mut [f32]; M],
    f: impl Fn([V; K], [V; M]) -> [V; M],
) {
    let full = n / LANES * LANES;
    let r = n - full;
    // The partial block, padded, in and out (copied only when there is one).
    let mut tail_in = [[0.0; LANES]; K];
    let mut tail_io = [[0.0; LANES]; M];
    if r > 0 {
        for (t, s) in tail_in.iter_mut().zip(&ins) {
            t[..r].copy_from_slice(&s[full..n]);
        }
        for (t, s) in tail_io.iter_mut().zip(&io) {
            t[..r].copy_from_slice(&s[full..n]);
        }
    }
    for j in (0..n).step_by(LANES) {
        let whole = j < full;
        let block = |s: &[f32], t: &V| -> V {
            if whole {
                s[j..j + LANES].try_into().expect("a whole block")
            } else {
                *t
            }
        };
        let x: [V; K] = std::array::from_fn(|k| block(ins[k], &tail_in[k]));
        let y: [V; M] = std::array::from_fn(|m| block(io[m], &tail_io[m]));
        for ((out, t), v) in io.iter_mut().zip(tail_io.iter_mut()).zip(f(x, y)) {
            if whole {
                out[j..j + LANES].copy_from_slice(&v);
            } else {
                *t = v;
            }
        }
    }
    if r > 0 {
        for (s, t) in io.iter_mut().zip(&tail_io) {
            s[full..n].copy_from_slice(&t[..r]);
        }
    }
}

/// Whether the AVX2 builds of the cells' loops may run (the CPU has AVX2). Both builds use
/// the same operations in the same order, so they give the same bits.
#[inline(always)]
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::{sigmoid, tanh};

    #[inline(always)]
    fn map(v: &mut [f32], f: impl Fn(f32) -> f32) {
        for x in v.iter_mut() {
            *x = f(*x);
        }
    }

    /// The loops as the cells run them on this CPU (AVX2 where it has it).
    fn sigmoid_slice(v: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2")]
            unsafe fn wide(v: &mut [f32]) {
                map(v, sigmoid)
            }
            if super::has_avx2() {
                // SAFETY: the CPU has AVX2.
                return unsafe { wide(v) };
            }
        }
        map(v, sigmoid)
    }

    fn tanh_slice(v: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2")]
            unsafe fn wide(v: &mut [f32]) {
                map(v, tanh)
            }
            if super::has_avx2() {
                // SAFETY: the CPU has AVX2.
                return unsafe { wide(v) };
            }
        }
        map(v, tanh)
    }

    /// Error in units of f32's spacing at the true value.
    fn ulps(got: f32, want: f64) -> f64 {
        let w = want as f32;
        let spacing = (f32::from_bits(w.abs().to_bits() + 1) - w.abs()) as f64;
        (got as f64 - want).abs() / spacing.max(f32::MIN_POSITIVE as f64)
    }

    fn grid() -> Vec<f32> {
        let mut xs: Vec<f32> = (-200_000..=200_000).map(|i| i as f32 * 1e-4).collect();
        xs.extend((-2000..=2000).map(|i| i as f32 * 0.05));
        xs.extend([
            1e-30,
            -1e-30,
            1e-8,
            -3e-6,
            0.0,
            -0.0,
            0.4,
            -0.4,
            0.399_999_98,
        ]);
        xs
    }

    #[test]
    fn sigmoid_and_tanh_are_within_3_ulps_of_f64() {
        let (mut ws, mut wt) = (0.0f64, 0.0f64);
        for x in grid() {
            let xd = x as f64;
            let s = 1.0 / (1.0 + (-xd).exp());
            if x >= -80.0 {
                ws = ws.max(ulps(sigmoid(x), s));
            } else {
                // Below the clamp the value is sigmoid(-80), 2e-35, for a true one below it.
                assert!(sigmoid(x) < 2e-35 && s < 2e-35, "sigmoid({x})");
            }
            wt = wt.max(ulps(tanh(x), xd.tanh()));
        }
        assert!(ws <= 3.0, "sigmoid: {ws} ulps");
        assert!(wt <= 3.0, "tanh: {wt} ulps");
    }

    #[test]
    fn the_slices_give_the_scalar_bits_and_edge_values() {
        let xs = grid();
        let mut s = xs.clone();
        sigmoid_slice(&mut s);
        let mut t = xs.clone();
        tanh_slice(&mut t);
        // One element at a time, no vectors, against the vector loops.
        for ((x, a), b) in xs.iter().zip(&s).zip(&t) {
            let x = std::hint::black_box(*x);
            assert_eq!(a.to_bits(), sigmoid(x).to_bits(), "sigmoid({x})");
            assert_eq!(b.to_bits(), tanh(x).to_bits(), "tanh({x})");
        }
        assert_eq!(sigmoid(f32::INFINITY), 1.0);
        assert!(sigmoid(f32::NEG_INFINITY) < 1e-30);
        assert_eq!(tanh(f32::INFINITY), 1.0);
        assert_eq!(tanh(f32::NEG_INFINITY), -1.0);
        assert!(sigmoid(f32::NAN).is_nan() && tanh(f32::NAN).is_nan());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(sigmoid(0.0), 0.5);
    }
}
