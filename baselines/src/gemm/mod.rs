//! Small dense matrix products for the MLPs: `C = beta * C + A B`, with explicit row and column
//! strides, sized for what these networks multiply (batch 1 to a few hundred rows, layers of a
//! few to a few hundred units).
//!
//! **The arithmetic is fixed by the definition, not by the tiling.** Every element of the product
//! is one fused multiply-add chain over `k` in order, `acc = fma(a[i][p], b[p][j], acc)` from
//! `acc = 0`, then `c = acc` (`beta = 0`) or `c = beta * c + acc`. The blocking only decides
//! which chains run side by side. So a row's result does not depend on how many rows are
//! multiplied with it (acting on one agent equals a batched forward's row), on the thread, or
//! on the CPU: with FMA hardware (x86-64 with AVX2 + FMA, chosen at run time; aarch64) or without
//! it, where `f32::mul_add` is computed in software, slowly but to the same bits.
//!
//! Unlike a general sgemm (which packs both operands into panels and pads the edges of its
//! register tiles), only `B` is copied, and only when its rows are not contiguous (the forward
//! pass's `W^T`, a few thousand values against a product of a hundred times that); narrow
//! outputs (a critic's single value) get tall tiles of their own instead of padding.

use std::cell::RefCell;

thread_local! {
    /// `B` copied row-contiguous when the caller's `B` is not (one per thread).
    static PACKED_B: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// Rows of a product below which a strided `B` is read in place rather than copied.
const PACK_FROM_ROWS: usize = 8;

/// Multiply-adds of a product from which its rows are split between the two cores
/// ([`crate::pair::join_if_parallel`]; about 40 us of one core, against a join's microsecond). A
/// split changes no bit: each element is the same chain whichever thread computes it.
const SPLIT_FROM_MACS: usize = 1 << 21;

/// Rows each half of a split product needs at least (a few register tiles).
const SPLIT_MIN_ROWS: usize = 16;

/// What the product is added to: `C` scaled (`c = beta * c + acc`, `c = acc` for `beta = 0`),
/// or a row vector of length `n` (`c = bias[j] + acc`: the bits of `C = bias`, then `beta = 1`).
#[derive(Clone, Copy)]
pub(crate) enum Add<'a> {
    Scaled(f32),
    Bias(&'a [f32]),
}

/// `C (m x n) = add + A (m x k) B (k x n)`; element `(i, j)` of `X` is `x[i * rsx + j * csx]`.
/// Strides are non-negative. See the module documentation for the exact arithmetic.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    rsa: usize,
    csa: usize,
    b: &[f32],
    rsb: usize,
    csb: usize,
    add: Add,
    c: &mut [f32],
    rsc: usize,
    csc: usize,
) {
    let (beta, bias) = match add {
        Add::Scaled(beta) => (beta, None),
        Add::Bias(bias) => {
            assert!(bias.len() >= n, "gemm: bias too short");
            (1.0, Some(bias))
        }
    };
    if m == 0 || n == 0 {
        return;
    }
    if k > 0 {
        assert!(a.len() > (m - 1) * rsa + (k - 1) * csa, "gemm: A too short");
        assert!(b.len() > (k - 1) * rsb + (n - 1) * csb, "gemm: B too short");
    }
    assert!(c.len() > (m - 1) * rsc + (n - 1) * csc, "gemm: C too short");
    let mats = Mats {
        a: a.as_ptr(),
        rsa,
        csa,
        b: b.as_ptr(),
        rsb,
        csb,
        c: c.as_mut_ptr(),
        rsc,
        csc,
        beta,
        bias: bias.map_or(std::ptr::null(), |v| v.as_ptr()),
    };
    if csb == 1 || m < PACK_FROM_ROWS || k == 0 {
        // SAFETY: the asserts above bound every index the kernel touches.
        unsafe { split(m, k, n, mats) };
        return;
    }
    // The buffer is taken out of the thread's cell for the product, not borrowed across it:
    // `split` may wait in a join, and a waiting thread helps with other posted work, which can
    // be another product on this thread (a half of a learner's own join, or another run's in a
    // suite): with the cell borrowed that product panicked ("RefCell already borrowed", seen
    // in `eftb suite run suites/quick.toml`, 2 of 270 runs). A nested product now packs into a
    // buffer of its own.
    let mut packed = PACKED_B.with(|cell| std::mem::take(&mut *cell.borrow_mut()));
    pack_b(b, k, n, rsb, csb, &mut packed);
    let packed_mats = Mats {
        b: packed.as_ptr(),
        rsb: n,
        csb: 1,
        ..mats
    };
    // SAFETY: `packed` is `k x n` row-major; A and C are bounded by the asserts above.
    unsafe { split(m, k, n, packed_mats) };
    PACKED_B.with(|cell| {
        let mut kept = cell.borrow_mut();
        if kept.capacity() < packed.capacity() {
            *kept = packed;
        }
    });
}

/// The operands, sendable to the other core for one half of a split product: the halves
/// write disjoint rows of `C` and only read `A`, `B` and the bias, which outlive the join.
#[derive(Clone, Copy)]
struct Half(Mats);

// SAFETY: see `Half`: disjoint writes, shared reads of buffers that outlive the join.
unsafe impl Send for Half {}

/// [`dispatch`], the rows split between the two cores where the product is large enough
/// ([`SPLIT_FROM_MACS`]) and rayon's pool has two threads; the same bits either way.
///
/// # Safety
/// As [`dispatch`].
unsafe fn split(m: usize, k: usize, n: usize, x: Mats) {
    if m * k * n < SPLIT_FROM_MACS || m < 2 * SPLIT_MIN_ROWS || !may_split() {
        dispatch(m, k, n, x);
        return;
    }
    // The top half a multiple of 8 rows: whole register tiles on both sides.
    let top = (m / 2).div_ceil(8) * 8;
    let (hi, lo) = (Half(x), Half(x.at(top, 0)));
    crate::pair::join_if_parallel(
        move || {
            let h = hi;
            // SAFETY: rows `0..top` of the caller's bounded product.
            unsafe { dispatch(top, k, n, h.0) }
        },
        move || {
            let h = lo;
            // SAFETY: rows `top..m` of the caller's bounded product.
            unsafe { dispatch(m - top, k, n, h.0) }
        },
    );
}

/// Whether products may be split across threads: always, except in the tests that compare a
/// split product with the same product on one thread ([`serial`]).
#[inline(always)]
fn may_split() -> bool {
    #[cfg(test)]
    {
        !FORCE_SERIAL.with(|f| f.get())
    }
    #[cfg(not(test))]
    {
        true
    }
}

#[cfg(test)]
thread_local! {
    static FORCE_SERIAL: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Run `f` with every product on this thread unsplit.
#[cfg(test)]
fn serial<T>(f: impl FnOnce() -> T) -> T {
    FORCE_SERIAL.with(|x| x.set(true));
    let out = f();
    FORCE_SERIAL.with(|x| x.set(false));
    out
}

/// `out = B` row-major (`out[p * n + j] = b[p * rsb + j * csb]`), `k x n`. The usual case is the
/// forward pass's `W^T` (`rsb = 1`: `B`'s columns are contiguous), a transpose, done in 8 x 8
/// blocks in registers where the CPU has AVX (it was a tenth of a training step's time one
/// element at a time). An exact copy either way.
pub(crate) fn pack_b(b: &[f32], k: usize, n: usize, rsb: usize, csb: usize, out: &mut Vec<f32>) {
    out.clear();
    out.resize(k * n, 0.0);
    if k == 0 || n == 0 {
        return;
    }
    assert!(
        b.len() > (k - 1) * rsb + (n - 1) * csb,
        "pack_b: B too short"
    );
    let (mut kb, mut nb) = (0, 0);
    #[cfg(target_arch = "x86_64")]
    {
        if rsb == 1 && simd() && std::is_x86_feature_detected!("avx") {
            (kb, nb) = (k / 8 * 8, n / 8 * 8);
            // SAFETY: the assert bounds every read (`p < kb <= k`, `j < nb <= n`); writes are
            // inside `out`, `k x n`.
            unsafe { avx2::transpose_blocks(b, csb, kb, nb, n, out) };
        }
    }
    // What the blocks did not cover: every row past `kb`, every column past `nb`.
    for p in 0..k {
        let j0 = if p < kb { nb } else { 0 };
        for j in j0..n {
            out[p * n + j] = b[p * rsb + j * csb];
        }
    }
}

/// The three operands as raw pointers with their strides, and `beta`.
#[derive(Clone, Copy)]
struct Mats {
    a: *const f32,
    rsa: usize,
    csa: usize,
    b: *const f32,
    rsb: usize,
    csb: usize,
    c: *mut f32,
    rsc: usize,
    csc: usize,
    beta: f32,
    /// A row vector added instead of `beta * C` (`c = bias[j] + acc`), or null.
    bias: *const f32,
}

impl Mats {
    /// The same matrices from row `i` and column `j` of the product on.
    #[inline(always)]
    unsafe fn at(self, i: usize, j: usize) -> Self {
        Self {
            a: self.a.add(i * self.rsa),
            b: self.b.add(j * self.csb),
            c: self.c.add(i * self.rsc + j * self.csc),
            bias: if self.bias.is_null() {
                self.bias
            } else {
                self.bias.add(j)
            },
            ..self
        }
    }
}

/// Whether the SIMD kernels may be used where the CPU has them: always, except in this
/// module's tests that force the portable scalar kernels on this thread ([`force_scalar`]).
#[inline(always)]
fn simd() -> bool {
    #[cfg(test)]
    {
        !FORCE_SCALAR.with(|f| f.get())
    }
    #[cfg(not(test))]
    {
        true
    }
}

/// Whether the AVX-512 kernel may be used where the CPU has it: unless the environment variable
/// `EFTB_GEMM_AVX2` is set (read once per process: the same bits, for timing the two kernels
/// against each other), and except in this module's tests that hold the kernels to AVX2
/// ([`force_avx2`]) or to the scalar ones.
#[inline(always)]
fn wide() -> bool {
    static WIDE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let allowed = *WIDE.get_or_init(|| std::env::var_os("EFTB_GEMM_AVX2").is_none());
    #[cfg(test)]
    {
        allowed && simd() && !FORCE_AVX2.with(|f| f.get())
    }
    #[cfg(not(test))]
    {
        allowed
    }
}

#[cfg(test)]
thread_local! {
    static FORCE_SCALAR: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static FORCE_AVX2: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Run `f` with the AVX2 kernels at most on this thread, as on a CPU without AVX-512.
#[cfg(test)]
fn force_avx2<T>(f: impl FnOnce() -> T) -> T {
    FORCE_AVX2.with(|x| x.set(true));
    let out = f();
    FORCE_AVX2.with(|x| x.set(false));
    out
}

/// Run `f` with the scalar kernels (and the scalar packing) on this thread, as on a CPU
/// without AVX2 and FMA.
#[cfg(test)]
fn force_scalar<T>(f: impl FnOnce() -> T) -> T {
    FORCE_SCALAR.with(|x| x.set(true));
    let out = f();
    FORCE_SCALAR.with(|x| x.set(false));
    out
}

/// The widest kernel this CPU runs (AVX-512, AVX2 + FMA, or the portable one); every one
/// computes the same bits.
///
/// # Safety
/// Every index the kernel derives from `m`, `k`, `n` and the strides must lie inside the buffers.
unsafe fn dispatch(m: usize, k: usize, n: usize, x: Mats) {
    #[cfg(target_arch = "x86_64")]
    {
        if x.csb == 1 && wide() && std::is_x86_feature_detected!("avx512f") {
            return avx512::kernel(m, k, n, x);
        }
        if simd() && std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return if x.csb == 1 {
                avx2::kernel(m, k, n, x)
            } else {
                avx2::kernel_strided(m, k, n, x)
            };
        }
    }
    if x.csb == 1 {
        kernel::<true>(m, k, n, x)
    } else {
        kernel::<false>(m, k, n, x)
    }
}

/// Blocks the product into register tiles of scalars: `ROWS x 8` where the output is wide, tall
/// `8 x 1` columns where it is narrow (a value head), single rows and columns at the edges.
#[inline(always)]
unsafe fn kernel<const UNIT_CSB: bool>(m: usize, k: usize, n: usize, x: Mats) {
    if n < 8 {
        narrow::<UNIT_CSB>(m, k, n, x);
        return;
    }
    let mut i = 0;
    while i + 4 <= m {
        row_block::<4, UNIT_CSB>(k, n, x.at(i, 0));
        i += 4;
    }
    while i < m {
        row_block::<1, UNIT_CSB>(k, n, x.at(i, 0));
        i += 1;
    }
}

/// A product with fewer than 8 columns: columns of 8 rows at a time.
#[inline(always)]
unsafe fn narrow<const UNIT_CSB: bool>(m: usize, k: usize, n: usize, x: Mats) {
    let mut i = 0;
    while i + 8 <= m {
        for j in 0..n {
            tile::<8, 1, UNIT_CSB>(k, x.at(i, j));
        }
        i += 8;
    }
    while i < m {
        for j in 0..n {
            tile::<1, 1, UNIT_CSB>(k, x.at(i, j));
        }
        i += 1;
    }
}

/// `MR` rows of the product, all columns, in `MR x 8` tiles and single columns.
#[inline(always)]
unsafe fn row_block<const MR: usize, const UNIT_CSB: bool>(k: usize, n: usize, x: Mats) {
    let mut j = 0;
    while j + 8 <= n {
        tile::<MR, 8, UNIT_CSB>(k, x.at(0, j));
        j += 8;
    }
    while j < n {
        tile::<MR, 1, UNIT_CSB>(k, x.at(0, j));
        j += 1;
    }
}

/// One `MR x NR` block of the product: `MR * NR` chains side by side, each over all of `k`.
/// `UNIT_CSB`: `B`'s rows are contiguous (the caller checked `csb == 1`).
#[inline(always)]
unsafe fn tile<const MR: usize, const NR: usize, const UNIT_CSB: bool>(k: usize, x: Mats) {
    let mut acc = [[0.0f32; NR]; MR];
    for p in 0..k {
        let bp = x.b.add(p * x.rsb);
        let mut bv = [0.0f32; NR];
        for (l, v) in bv.iter_mut().enumerate() {
            *v = *bp.add(if UNIT_CSB { l } else { l * x.csb });
        }
        let ap = x.a.add(p * x.csa);
        for (r, row) in acc.iter_mut().enumerate() {
            let av = *ap.add(r * x.rsa);
            for (s, &bl) in row.iter_mut().zip(&bv) {
                *s = av.mul_add(bl, *s);
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        for (l, &s) in row.iter().enumerate() {
            store(x, r, l, s);
        }
    }
}

/// `c[r][l] = s`, `beta * c[r][l] + s`, or `bias[l] + s`.
#[inline(always)]
unsafe fn store(x: Mats, r: usize, l: usize, s: f32) {
    let cp = x.c.add(r * x.rsc + l * x.csc);
    *cp = if !x.bias.is_null() {
        *x.bias.add(l) + s
    } else if x.beta == 0.0 {
        s
    } else {
        x.beta * *cp + s
    };
}

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;

#[cfg(test)]
mod tests;
