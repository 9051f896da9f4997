//! The same chains in AVX2 registers: `6 x 16` tiles (twelve accumulators, two loads of `B`
//! and six broadcasts of `A` per step of `k`) and `6 x 8`, the last `n % 8` columns and outputs
//! narrower than 8 (a value head) in the scalar tiles; then pairs and single rows. For `B` with
//! contiguous rows; a strided `B` (a few rows, read in place) takes the scalar tiles, compiled
//! here with FMA.

use super::Mats;
use std::arch::x86_64::*;

/// `out[p * n + j] = b[j * csb + p]` for `p < kb`, `j < nb` (both multiples of 8), by 8 x 8
/// blocks: eight rows of `B^T` loaded, transposed in registers, stored as eight rows of `B`.
#[target_feature(enable = "avx")]
pub(super) unsafe fn transpose_blocks(
    b: &[f32],
    csb: usize,
    kb: usize,
    nb: usize,
    n: usize,
    out: &mut [f32],
) {
    let (src, dst) = (b.as_ptr(), out.as_mut_ptr());
    for j0 in (0..nb).step_by(8) {
        for p0 in (0..kb).step_by(8) {
            let r: [__m256; 8] =
                std::array::from_fn(|r| _mm256_loadu_ps(src.add((j0 + r) * csb + p0)));
            let t0 = _mm256_unpacklo_ps(r[0], r[1]);
            let t1 = _mm256_unpackhi_ps(r[0], r[1]);
            let t2 = _mm256_unpacklo_ps(r[2], r[3]);
            let t3 = _mm256_unpackhi_ps(r[2], r[3]);
            let t4 = _mm256_unpacklo_ps(r[4], r[5]);
            let t5 = _mm256_unpackhi_ps(r[4], r[5]);
            let t6 = _mm256_unpacklo_ps(r[6], r[7]);
            let t7 = _mm256_unpackhi_ps(r[6], r[7]);
            let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
            let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
            let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
            let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
            let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
            let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
            let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
            let rows = [
                _mm256_permute2f128_ps::<0x20>(u0, u4),
                _mm256_permute2f128_ps::<0x20>(u1, u5),
                _mm256_permute2f128_ps::<0x20>(u2, u6),
                _mm256_permute2f128_ps::<0x20>(u3, u7),
                _mm256_permute2f128_ps::<0x31>(u0, u4),
                _mm256_permute2f128_ps::<0x31>(u1, u5),
                _mm256_permute2f128_ps::<0x31>(u2, u6),
                _mm256_permute2f128_ps::<0x31>(u3, u7),
            ];
            for (q, row) in rows.iter().enumerate() {
                _mm256_storeu_ps(dst.add((p0 + q) * n + j0), *row);
            }
        }
    }
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn kernel_strided(m: usize, k: usize, n: usize, x: Mats) {
    super::kernel::<false>(m, k, n, x)
}

/// Steps of `k` per block of a long reduction ([`blocked`]): a block of `A` and of `B` (a
/// weight gradient's activations and output gradients, `KC` batch rows of each) stays in L2
/// while every tile of the product reads it.
pub(super) const KC: usize = 256;

thread_local! {
    /// The accumulators of a blocked product between its blocks (one per thread: the halves of
    /// a split product run on two).
    static ACC: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn kernel(m: usize, k: usize, n: usize, x: Mats) {
    if n < 8 {
        super::narrow::<true>(m, k, n, x);
        return;
    }
    if k > 2 * KC {
        ACC.with(|acc| blocked(m, k, n, x, &mut acc.borrow_mut()));
        return;
    }
    let mut i = 0;
    while i + 6 <= m {
        row_block::<6>(k, n, x.at(i, 0));
        i += 6;
    }
    while i + 2 <= m {
        row_block::<2>(k, n, x.at(i, 0));
        i += 2;
    }
    while i < m {
        row_block::<1>(k, n, x.at(i, 0));
        i += 1;
    }
}

/// A product with a long reduction (a weight gradient over a big batch: `k` is the batch) in
/// blocks of [`KC`] steps of `k`: each block runs every tile of the product, each accumulator
/// resuming from where the last block left it (stored exactly, as `f32`), so every element is
/// still the one chain over all of `k` in order; the last step writes `C` as the unblocked
/// kernel does. Without the blocks every tile streamed all of `A` and `B` from memory.
#[inline(always)]
unsafe fn blocked(m: usize, k: usize, n: usize, x: Mats, acc: &mut Vec<f32>) {
    acc.clear();
    acc.resize(m * n, 0.0);
    let s = acc.as_mut_ptr();
    let mut p0 = 0;
    while p0 < k {
        let kb = KC.min(k - p0);
        let xb = Mats {
            a: x.a.add(p0 * x.csa),
            b: x.b.add(p0 * x.rsb),
            ..x
        };
        let mut i = 0;
        while i + 6 <= m {
            resume_rows::<6>(kb, n, xb.at(i, 0), s.add(i * n), n);
            i += 6;
        }
        while i < m {
            resume_rows::<1>(kb, n, xb.at(i, 0), s.add(i * n), n);
            i += 1;
        }
        p0 += kb;
    }
    for i in 0..m {
        for j in 0..n {
            super::store(x.at(i, j), 0, 0, *s.add(i * n + j));
        }
    }
}

/// `MR` rows of a blocked product, all columns, the accumulators read from and written back to
/// `s` (row stride `rss`).
#[inline(always)]
unsafe fn resume_rows<const MR: usize>(k: usize, n: usize, x: Mats, s: *mut f32, rss: usize) {
    let mut j = 0;
    while j + 16 <= n {
        resume_vtile::<MR, 2>(k, x.at(0, j), s.add(j), rss);
        j += 16;
    }
    if j + 8 <= n {
        resume_vtile::<MR, 1>(k, x.at(0, j), s.add(j), rss);
        j += 8;
    }
    while j < n {
        for r in 0..MR {
            let mut a = *s.add(r * rss + j);
            for p in 0..k {
                a = (*x.a.add(r * x.rsa + p * x.csa)).mul_add(*x.b.add(p * x.rsb + j), a);
            }
            *s.add(r * rss + j) = a;
        }
        j += 1;
    }
}

/// [`vtile`] resuming its accumulators from `s` and leaving them there.
#[inline(always)]
unsafe fn resume_vtile<const MR: usize, const NV: usize>(
    k: usize,
    x: Mats,
    s: *mut f32,
    rss: usize,
) {
    let mut acc = [[_mm256_setzero_ps(); NV]; MR];
    for (r, row) in acc.iter_mut().enumerate() {
        for (v, a) in row.iter_mut().enumerate() {
            *a = _mm256_loadu_ps(s.add(r * rss + 8 * v));
        }
    }
    for p in 0..k {
        let bp = x.b.add(p * x.rsb);
        let mut bv = [_mm256_setzero_ps(); NV];
        for (v, b) in bv.iter_mut().enumerate() {
            *b = _mm256_loadu_ps(bp.add(8 * v));
        }
        let ap = x.a.add(p * x.csa);
        for (r, row) in acc.iter_mut().enumerate() {
            let av = _mm256_set1_ps(*ap.add(r * x.rsa));
            for (a, &b) in row.iter_mut().zip(&bv) {
                *a = _mm256_fmadd_ps(av, b, *a);
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        for (v, &a) in row.iter().enumerate() {
            _mm256_storeu_ps(s.add(r * rss + 8 * v), a);
        }
    }
}

/// `MR` rows, all columns: pairs of vectors, one vector, then the last `n % 8` columns one
/// scalar column at a time.
#[inline(always)]
unsafe fn row_block<const MR: usize>(k: usize, n: usize, x: Mats) {
    let mut j = 0;
    while j + 16 <= n {
        vtile::<MR, 2>(k, x.at(0, j));
        j += 16;
    }
    if j + 8 <= n {
        vtile::<MR, 1>(k, x.at(0, j));
        j += 8;
    }
    while j < n {
        super::tile::<MR, 1, true>(k, x.at(0, j));
        j += 1;
    }
}

/// `MR` rows by `NV` vectors of 8 columns.
#[inline(always)]
unsafe fn vtile<const MR: usize, const NV: usize>(k: usize, x: Mats) {
    let mut acc = [[_mm256_setzero_ps(); NV]; MR];
    for p in 0..k {
        let bp = x.b.add(p * x.rsb);
        let mut bv = [_mm256_setzero_ps(); NV];
        for (v, b) in bv.iter_mut().enumerate() {
            *b = _mm256_loadu_ps(bp.add(8 * v));
        }
        let ap = x.a.add(p * x.csa);
        for (r, row) in acc.iter_mut().enumerate() {
            let av = _mm256_set1_ps(*ap.add(r * x.rsa));
            for (s, &b) in row.iter_mut().zip(&bv) {
                *s = _mm256_fmadd_ps(av, b, *s);
            }
        }
    }
    let beta = _mm256_set1_ps(x.beta);
    for (r, row) in acc.iter().enumerate() {
        for (v, &s) in row.iter().enumerate() {
            if x.csc == 1 {
                let cp = x.c.add(r * x.rsc + 8 * v);
                let out = if !x.bias.is_null() {
                    _mm256_add_ps(_mm256_loadu_ps(x.bias.add(8 * v)), s)
                } else if x.beta == 0.0 {
                    s
                } else {
                    _mm256_add_ps(_mm256_mul_ps(beta, _mm256_loadu_ps(cp)), s)
                };
                _mm256_storeu_ps(cp, out);
            } else {
                let mut vals = [0.0f32; 8];
                _mm256_storeu_ps(vals.as_mut_ptr(), s);
                for (l, &val) in vals.iter().enumerate() {
                    super::store(x, r, 8 * v + l, val);
                }
            }
        }
    }
}
