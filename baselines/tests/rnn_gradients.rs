//! The recurrent layers' gradients against finite differences: of an independent f64
//! implementation (every weight, every input and the initial state; sequence lengths 1, 3 and 7;
//! episode starts in the middle; truncated backpropagation), and of the layer's own f32 forward.

mod rnn_ref;

use eftb_baselines::rnn::{Cell, GruCell, LstmCell};
use rnn_ref::{to64, Case};

/// `|fd - analytic| / (1 + |fd|)`.
fn rel(fd: f64, analytic: f32) -> f64 {
    (fd - analytic as f64).abs() / (1.0 + fd.abs())
}

/// Central differences (step 1e-6) of the f64 reference against the Rust layer's f32 gradients,
/// truncated at `bptt`: for each chunk `[t0, t1)` the state entering `t0` is the unperturbed
/// forward's (a constant, as the truncation treats it), a perturbed value acts only in the
/// chunk's steps, and only the chunk's loss terms count (with the final state's in the last
/// chunk). Returns the worst relative error; panics above `tol`, naming the entry.
fn check_against_f64<C: Cell>(case: &Case, bptt: Option<usize>, tol: f64) -> f64 {
    let k = bptt.unwrap_or(case.t);
    let (p, x, s0) = (to64(&case.params), to64(&case.x), to64(&case.state0));
    let mut chunks = Vec::new();
    let mut state = s0.clone();
    for t0 in (0..case.t).step_by(k) {
        let t1 = (t0 + k).min(case.t);
        let next = case.reference(&p, &x, &state, t0, t1).2;
        chunks.push((t0, t1, std::mem::replace(&mut state, next)));
    }
    let g = case.rust::<C>(bptt);
    let eps = 1e-6;
    let diff = |plus: f64, minus: f64| (plus - minus) / (2.0 * eps);
    let mut worst = 0.0f64;
    let mut check = |fd: f64, analytic: f32, what: String| {
        let e = rel(fd, analytic);
        assert!(
            e < tol,
            "{} T {} bptt {bptt:?} starts {}: {what}: fd {fd} analytic {analytic} (rel {e})",
            case.cell,
            case.t,
            case.starts.is_some()
        );
        worst = worst.max(e);
    };
    for q in 0..p.len() {
        let mut fd = 0.0;
        for (t0, t1, entry) in &chunks {
            let (mut pp, mut pm) = (p.clone(), p.clone());
            pp[q] += eps;
            pm[q] -= eps;
            fd += diff(
                case.reference(&pp, &x, entry, *t0, *t1).0,
                case.reference(&pm, &x, entry, *t0, *t1).0,
            );
        }
        check(fd, g.params[q], format!("parameter {q}"));
    }
    for r in 0..x.len() {
        let t = r / (case.b * case.i);
        let (t0, t1, entry) = &chunks[t / k];
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[r] += eps;
        xm[r] -= eps;
        let fd = diff(
            case.reference(&p, &xp, entry, *t0, *t1).0,
            case.reference(&p, &xm, entry, *t0, *t1).0,
        );
        check(fd, g.x[r], format!("input {r} (step {t})"));
    }
    let (t0, t1, _) = &chunks[0];
    for r in 0..s0.len() {
        let (mut sp, mut sm) = (s0.clone(), s0.clone());
        sp[r] += eps;
        sm[r] -= eps;
        let fd = diff(
            case.reference(&p, &x, &sp, *t0, *t1).0,
            case.reference(&p, &x, &sm, *t0, *t1).0,
        );
        check(fd, g.state0[r], format!("state0 {r}"));
    }
    worst
}

/// Sequence lengths 1, 3 and 7, without starts and with starts in the middle (at `T / 2`, and
/// one row at step 0), whole-sequence gradients.
fn every_entry<C: Cell>() {
    let mut worst = 0.0f64;
    for (n, t) in [1usize, 3, 7].into_iter().enumerate() {
        for starts in [None, Some(t / 2)] {
            let case = Case::new::<C>(3, 5, t, 3, 10 + n as u64, starts);
            worst = worst.max(check_against_f64::<C>(&case, None, 1e-5));
        }
    }
    // f32 against f64: measured under 3e-7, not a loose match.
    assert!(worst > 0.0 && worst < 1e-5, "worst {worst}");
}

#[test]
fn every_gru_weight_input_and_state_matches_f64_finite_differences() {
    every_entry::<GruCell>();
}

#[test]
fn every_lstm_weight_input_and_state_matches_f64_finite_differences() {
    every_entry::<LstmCell>();
}

/// Truncation to chunks of 1, 3 and 7 (= T: whole) steps, with a start inside the second chunk.
fn truncated<C: Cell>() {
    for bptt in [1, 3, 7] {
        let case = Case::new::<C>(3, 4, 7, 3, 30 + bptt as u64, Some(4));
        check_against_f64::<C>(&case, Some(bptt), 1e-5);
    }
    // A longer layer, more rows than a register tile, chunks that do not divide T.
    let case = Case::new::<C>(9, 11, 7, 8, 40, Some(2));
    check_against_f64::<C>(&case, Some(4), 1e-5);
}

#[test]
fn truncated_gru_gradients_match_chunked_finite_differences() {
    truncated::<GruCell>();
}

#[test]
fn truncated_lstm_gradients_match_chunked_finite_differences() {
    truncated::<LstmCell>();
}

/// Central differences of the layer's own f32 forward (step 5e-3), every weight: the analytic
/// gradient is the derivative of what the layer computes, not only of the reference.
fn f32_differences<C: Cell>() {
    let case = Case::new::<C>(3, 5, 7, 3, 50, Some(3));
    let g = case.rust::<C>(None);
    let eps = 5e-3f32;
    let mut worst = 0.0f64;
    for q in 0..case.params.len() {
        let (mut a, mut b) = (case.clone(), case.clone());
        a.params[q] += eps;
        b.params[q] -= eps;
        let fd = (a.rust_loss::<C>() - b.rust_loss::<C>()) / (2.0 * eps as f64);
        let e = rel(fd, g.params[q]);
        assert!(
            e < 5e-4,
            "{} parameter {q}: fd {fd} analytic {} (rel {e})",
            case.cell,
            g.params[q]
        );
        worst = worst.max(e);
    }
    assert!(worst > 0.0);
}

#[test]
fn gru_gradients_match_f32_finite_differences_of_its_own_forward() {
    f32_differences::<GruCell>();
}

#[test]
fn lstm_gradients_match_f32_finite_differences_of_its_own_forward() {
    f32_differences::<LstmCell>();
}

/// The f32 forward (outputs and final state) against the f64 reference.
fn forward_matches<C: Cell>() {
    for (t, starts) in [(1, None), (7, Some(3)), (25, Some(11))] {
        let case = Case::new::<C>(9, 16, t, 10, 60 + t as u64, starts);
        let g = case.rust::<C>(None);
        let (p, x, s0) = (to64(&case.params), to64(&case.x), to64(&case.state0));
        let (loss, outs, _) = case.reference(&p, &x, &s0, 0, t);
        let worst = outs
            .iter()
            .zip(&g.out)
            .map(|(a, b)| (a - *b as f64).abs())
            .fold(0.0f64, f64::max);
        assert!(
            worst < 1e-6,
            "{} T {t}: worst output error {worst}",
            case.cell
        );
        assert!(
            (loss - g.loss).abs() < 1e-4 * (1.0 + loss.abs()),
            "loss {loss} vs {}",
            g.loss
        );
        assert!((case.reference_loss() - loss).abs() < 1e-12);
    }
}

#[test]
fn gru_forward_matches_the_f64_reference() {
    forward_matches::<GruCell>();
}

#[test]
fn lstm_forward_matches_the_f64_reference() {
    forward_matches::<LstmCell>();
}
