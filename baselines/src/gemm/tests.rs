//! The kernels against the definition, bit for bit: every shape and layout, the SIMD and the
//! scalar kernels, the packing copy, the bias, and a row's independence from its neighbours.

use super::{gemm, pack_b, serial, Add};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The definition, one element at a time.
#[allow(clippy::too_many_arguments)]
fn reference(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    (rsa, csa): (usize, usize),
    b: &[f32],
    (rsb, csb): (usize, usize),
    beta: f32,
    c: &mut [f32],
    (rsc, csc): (usize, usize),
) {
    for i in 0..m {
        for j in 0..n {
            let mut acc = 0.0f32;
            for p in 0..k {
                acc = a[i * rsa + p * csa].mul_add(b[p * rsb + j * csb], acc);
            }
            let ci = i * rsc + j * csc;
            c[ci] = if beta == 0.0 { acc } else { beta * c[ci] + acc };
        }
    }
}

#[test]
fn every_shape_and_layout_gives_the_definitions_bits() {
    every_shape_and_layout();
}

/// The portable kernels (a CPU without AVX2 and FMA, e.g. ARM) against the same
/// definition: the same bits as the SIMD kernels, which the test above holds to it.
/// The AVX2 kernels (a CPU without AVX-512) against the same definition.
#[test]
fn the_avx2_kernels_give_the_definitions_bits_too() {
    super::force_avx2(every_shape_and_layout);
    super::force_avx2(a_long_reduction);
    assert!(super::wide(), "forcing ends with the closure");
}

#[test]
fn the_scalar_kernels_give_the_definitions_bits_too() {
    super::force_scalar(every_shape_and_layout);
    super::force_scalar(packing_copies_b_exactly);
    assert!(super::simd(), "forcing ends with the closure");
}

fn every_shape_and_layout() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let dims = [1usize, 2, 3, 5, 8, 15, 16, 17, 19, 21, 33, 64, 130];
    let mut cases = 0;
    for &m in &dims {
        for &k in &[0usize, 1, 2, 17, 64, 128] {
            for &n in &dims {
                for layout in 0..8u8 {
                    let (ta, tb, tc) = (layout & 1 == 1, layout & 2 == 2, layout & 4 == 4);
                    let sa = if ta { (1, m) } else { (k, 1) };
                    let sb = if tb { (1, k) } else { (n, 1) };
                    let sc = if tc { (1, m) } else { (n, 1) };
                    let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
                    let b: Vec<f32> = (0..k * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
                    let c0: Vec<f32> = (0..m * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
                    for beta in [0.0f32, 1.0, 0.5] {
                        let mut want = c0.clone();
                        reference(m, k, n, &a, sa, &b, sb, beta, &mut want, sc);
                        let mut got = c0.clone();
                        gemm(
                            m,
                            k,
                            n,
                            &a,
                            sa.0,
                            sa.1,
                            &b,
                            sb.0,
                            sb.1,
                            Add::Scaled(beta),
                            &mut got,
                            sc.0,
                            sc.1,
                        );
                        let same = want
                            .iter()
                            .zip(&got)
                            .all(|(w, g)| w.to_bits() == g.to_bits());
                        assert!(same, "m {m} k {k} n {n} layout {layout} beta {beta}");
                        cases += 1;
                    }
                }
            }
        }
    }
    assert_eq!(cases, 13 * 6 * 13 * 8 * 3);
}

#[test]
fn packing_copies_b_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for &(k, n) in &[
        (19, 64),
        (64, 64),
        (17, 64),
        (64, 1),
        (9, 15),
        (8, 8),
        (3, 130),
        (130, 9),
    ] {
        for (rsb, csb) in [(1, k), (n, 1), (2, 2 * k)] {
            let b: Vec<f32> = (0..(k - 1) * rsb + (n - 1) * csb + 1)
                .map(|_| rng.gen_range(-1.0..1.0))
                .collect();
            let mut out = vec![f32::NAN; 3];
            pack_b(&b, k, n, rsb, csb, &mut out);
            let want: Vec<f32> = (0..k)
                .flat_map(|p| (0..n).map(move |j| (p, j)))
                .map(|(p, j)| b[p * rsb + j * csb])
                .collect();
            assert_eq!(out, want, "k {k} n {n} rsb {rsb} csb {csb}");
        }
    }
}

#[test]
fn a_bias_gives_the_bits_of_copying_it_first() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for &(m, k, n) in &[
        (1, 19, 64),
        (7, 17, 64),
        (128, 64, 64),
        (130, 64, 1),
        (9, 64, 2),
        (13, 5, 19),
    ] {
        let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let w: Vec<f32> = (0..n * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let bias: Vec<f32> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut want: Vec<f32> = (0..m).flat_map(|_| bias.iter().copied()).collect();
        gemm(
            m,
            k,
            n,
            &a,
            k,
            1,
            &w,
            1,
            k,
            Add::Scaled(1.0),
            &mut want,
            n,
            1,
        );
        let mut got = vec![f32::NAN; m * n];
        gemm(
            m,
            k,
            n,
            &a,
            k,
            1,
            &w,
            1,
            k,
            Add::Bias(&bias),
            &mut got,
            n,
            1,
        );
        let same = want
            .iter()
            .zip(&got)
            .all(|(w, g)| w.to_bits() == g.to_bits());
        assert!(same, "m {m} k {k} n {n}");
    }
}

#[test]
fn a_row_does_not_depend_on_the_rows_beside_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (m, k, n) = (37, 19, 64);
    let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let w: Vec<f32> = (0..n * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let mut all = vec![0.0; m * n];
    // B = W^T, as the forward pass reads it.
    gemm(
        m,
        k,
        n,
        &a,
        k,
        1,
        &w,
        1,
        k,
        Add::Scaled(0.0),
        &mut all,
        n,
        1,
    );
    for i in 0..m {
        let mut one = vec![0.0; n];
        gemm(
            1,
            k,
            n,
            &a[i * k..(i + 1) * k],
            k,
            1,
            &w,
            1,
            k,
            Add::Scaled(0.0),
            &mut one,
            n,
            1,
        );
        assert_eq!(one, all[i * n..(i + 1) * n], "row {i}");
    }
}

/// A product large enough to be split between the cores gives the bits of the same product on
/// one thread, and the definition's, for the strided and the contiguous `B` and a bias.
#[test]
fn a_split_product_gives_the_bits_of_one_thread() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (m, k, n, strided) in [
        (2688, 189, 128, true),
        (2688, 128, 128, false),
        (301, 97, 129, true),
    ] {
        let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let b: Vec<f32> = (0..k * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let bias: Vec<f32> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        // `B` as `W^T` (columns contiguous) or row-major.
        let (rsb, csb) = if strided { (1, k) } else { (n, 1) };
        let run = |c: &mut Vec<f32>| {
            gemm(m, k, n, &a, k, 1, &b, rsb, csb, Add::Bias(&bias), c, n, 1);
        };
        let mut par = vec![0.0f32; m * n];
        run(&mut par);
        let mut one = vec![0.0f32; m * n];
        serial(|| run(&mut one));
        assert!(
            par.iter()
                .zip(&one)
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "{m}x{k}x{n}: the split product differs"
        );
        let mut want = vec![0.0f32; m * n];
        reference(m, k, n, &a, (k, 1), &b, (rsb, csb), 0.0, &mut want, (n, 1));
        for (i, w) in want.iter_mut().enumerate() {
            *w += bias[i % n];
        }
        assert!(par
            .iter()
            .zip(&want)
            .all(|(x, y)| x.to_bits() == y.to_bits()));
    }
}

/// Long reductions (a weight gradient over a big batch), which the SIMD kernel runs in blocks of
/// `k`: the definition's bits for every beta, a bias, edge columns and a strided `B`.
#[test]
fn a_long_reduction_gives_the_definitions_bits() {
    a_long_reduction();
}

fn a_long_reduction() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for (m, k, n, strided, beta) in [
        (64, 3000, 64, false, 0.0),
        (13, 1300, 23, false, 0.5),
        (7, 777, 9, true, 1.0),
        (20, 513, 17, false, 0.0),
    ] {
        let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let b: Vec<f32> = (0..k * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let c0: Vec<f32> = (0..m * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        // `A` as a transpose (the weight gradient's `X^T`: rows contiguous down the batch).
        let (rsa, csa) = (1, m);
        let (rsb, csb) = if strided { (1, k) } else { (n, 1) };
        let mut got = c0.clone();
        gemm(
            m,
            k,
            n,
            &a,
            rsa,
            csa,
            &b,
            rsb,
            csb,
            Add::Scaled(beta),
            &mut got,
            n,
            1,
        );
        let mut want = c0.clone();
        reference(
            m,
            k,
            n,
            &a,
            (rsa, csa),
            &b,
            (rsb, csb),
            beta,
            &mut want,
            (n, 1),
        );
        assert!(
            got.iter()
                .zip(&want)
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "{m}x{k}x{n} strided {strided} beta {beta}"
        );
        let bias: Vec<f32> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut got = vec![0.0f32; m * n];
        gemm(
            m,
            k,
            n,
            &a,
            rsa,
            csa,
            &b,
            rsb,
            csb,
            Add::Bias(&bias),
            &mut got,
            n,
            1,
        );
        let mut want = vec![0.0f32; m * n];
        reference(
            m,
            k,
            n,
            &a,
            (rsa, csa),
            &b,
            (rsb, csb),
            0.0,
            &mut want,
            (n, 1),
        );
        for (i, w) in want.iter_mut().enumerate() {
            *w += bias[i % n];
        }
        assert!(
            got.iter()
                .zip(&want)
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "bias"
        );
    }
}
