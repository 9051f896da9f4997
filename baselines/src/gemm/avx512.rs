//! The same chains in AVX-512 registers, where the CPU has them: `8 x 32` tiles (16
//! accumulators, two loads of `B` and eight broadcasts of `A` per step of `k`), `8 x 16` and the
//! last `n % 16` columns in one masked vector (the lanes past `n` are loaded as zeros and never
//! stored); then pairs and single rows. (Measured on MADDPG's critic, `benches/mlp.rs`: `6 x 32`
//! tiles ran 9-17 % slower, `12 x 32` and `6 x 64` spilled their accumulators to the stack and
//! ran at half speed.) On a CPU that executes 512-bit FMAs at full width
//! (AMD Zen 5, Intel server cores) it does twice the AVX2 kernel's multiply-adds per cycle; each
//! lane is the same `fma` chain over `k` in order, so the bits are the AVX2 kernel's and the
//! scalar definition's. Outputs narrower than 8 columns take the scalar tall tiles, as in AVX2.

use super::avx2::KC;
use super::Mats;
use std::arch::x86_64::*;

/// Lanes of one vector.
const L: usize = 16;

thread_local! {
    /// The accumulators of a blocked product between its blocks (one per thread).
    static ACC: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The mask of the first `r` lanes (`0 < r <= 16`).
#[inline(always)]
fn lanes(r: usize) -> __mmask16 {
    if r >= L {
        0xFFFF
    } else {
        ((1u32 << r) - 1) as __mmask16
    }
}

#[target_feature(enable = "avx512f,avx2,fma")]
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
    while i + 8 <= m {
        row_block::<8>(k, n, x.at(i, 0));
        i += 8;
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

/// `MR` rows, all columns: pairs of vectors of 16, one vector, then the rest in one masked vector.
#[inline(always)]
unsafe fn row_block<const MR: usize>(k: usize, n: usize, x: Mats) {
    let mut j = 0;
    while j + 2 * L <= n {
        vtile::<MR, 2>(k, x.at(0, j), 0xFFFF);
        j += 2 * L;
    }
    if j + L <= n {
        vtile::<MR, 1>(k, x.at(0, j), 0xFFFF);
        j += L;
    }
    if j < n {
        vtile::<MR, 1>(k, x.at(0, j), lanes(n - j));
    }
}

/// `MR` rows by `NV` vectors of 16 columns; `last` masks the lanes of the last vector.
#[inline(always)]
unsafe fn vtile<const MR: usize, const NV: usize>(k: usize, x: Mats, last: __mmask16) {
    let mask = |v: usize| if v + 1 == NV { last } else { 0xFFFF };
    let mut acc = [[_mm512_setzero_ps(); NV]; MR];
    for p in 0..k {
        let bp = x.b.add(p * x.rsb);
        let mut bv = [_mm512_setzero_ps(); NV];
        for (v, b) in bv.iter_mut().enumerate() {
            *b = _mm512_maskz_loadu_ps(mask(v), bp.add(L * v));
        }
        let ap = x.a.add(p * x.csa);
        for (r, row) in acc.iter_mut().enumerate() {
            let av = _mm512_set1_ps(*ap.add(r * x.rsa));
            for (s, &b) in row.iter_mut().zip(&bv) {
                *s = _mm512_fmadd_ps(av, b, *s);
            }
        }
    }
    let beta = _mm512_set1_ps(x.beta);
    for (r, row) in acc.iter().enumerate() {
        for (v, &s) in row.iter().enumerate() {
            let mk = mask(v);
            if x.csc == 1 {
                let cp = x.c.add(r * x.rsc + L * v);
                let out = if !x.bias.is_null() {
                    _mm512_add_ps(_mm512_maskz_loadu_ps(mk, x.bias.add(L * v)), s)
                } else if x.beta == 0.0 {
                    s
                } else {
                    _mm512_add_ps(_mm512_mul_ps(beta, _mm512_maskz_loadu_ps(mk, cp)), s)
                };
                _mm512_mask_storeu_ps(cp, mk, out);
            } else {
                let mut vals = [0.0f32; L];
                _mm512_storeu_ps(vals.as_mut_ptr(), s);
                for (l, &val) in vals.iter().enumerate().take(mk.count_ones() as usize) {
                    super::store(x, r, L * v + l, val);
                }
            }
        }
    }
}

/// A long reduction in blocks of [`KC`] steps of `k`, each accumulator resuming from where the
/// last block left it (stored exactly), as the AVX2 kernel's `blocked`: every element is still
/// the one chain over all of `k` in order.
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
        while i + 8 <= m {
            resume_rows::<8>(kb, n, xb.at(i, 0), s.add(i * n), n);
            i += 8;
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
    while j + 2 * L <= n {
        resume_vtile::<MR, 2>(k, x.at(0, j), s.add(j), rss, 0xFFFF);
        j += 2 * L;
    }
    if j + L <= n {
        resume_vtile::<MR, 1>(k, x.at(0, j), s.add(j), rss, 0xFFFF);
        j += L;
    }
    if j < n {
        resume_vtile::<MR, 1>(k, x.at(0, j), s.add(j), rss, lanes(n - j));
    }
}

/// [`vtile`] resuming its accumulators from `s` and leaving them there.
#[inline(always)]
unsafe fn resume_vtile<const MR: usize, const NV: usize>(
    k: usize,
    x: Mats,
    s: *mut f32,
    rss: usize,
    last: __mmask16,
) {
    let mask = |v: usize| if v + 1 == NV { last } else { 0xFFFF };
    let mut acc = [[_mm512_setzero_ps(); NV]; MR];
    for (r, row) in acc.iter_mut().enumerate() {
        for (v, a) in row.iter_mut().enumerate() {
            *a = _mm512_maskz_loadu_ps(mask(v), s.add(r * rss + L * v));
        }
    }
    for p in 0..k {
        let bp = x.b.add(p * x.rsb);
        let mut bv = [_mm512_setzero_ps(); NV];
        for (v, b) in bv.iter_mut().enumerate() {
            *b = _mm512_maskz_loadu_ps(mask(v), bp.add(L * v));
        }
        let ap = x.a.add(p * x.csa);
        for (r, row) in acc.iter_mut().enumerate() {
            let av = _mm512_set1_ps(*ap.add(r * x.rsa));
            for (a, &b) in row.iter_mut().zip(&bv) {
                *a = _mm512_fmadd_ps(av, b, *a);
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        for (v, &a) in row.iter().enumerate() {
            _mm512_mask_storeu_ps(s.add(r * rss + L * v), mask(v), a);
        }
    }
}
