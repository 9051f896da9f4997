//! The recurrent layers' behaviour beyond the gradients' values: truncation cuts the gradient
//! exactly, a start resets the state exactly, acting step by step gives the bits of the batched
//! forward, bad truncation lengths are refused, and checkpoints round-trip and validate.

mod rnn_ref;

use eftb_baselines::rnn::{
    check_bptt, Cell, Gru, GruCell, Lstm, LstmCell, Recurrent, RnnError, SeqCache, SeqGrads,
    SeqShape, StepScratch,
};
use rnn_ref::Case;

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn layer<C: Cell>(case: &Case) -> Recurrent<C> {
    Recurrent::<C>::from_params(case.i, case.h, case.params.clone())
}

/// Gradients of `case` with `d_out` and `d_last` given, truncated at `bptt`.
fn grads<C: Cell>(
    case: &Case,
    d_out: &[f32],
    d_last: &[f32],
    bptt: Option<usize>,
) -> [Vec<f32>; 3] {
    let net = layer::<C>(case);
    let mut cache = SeqCache::default();
    let shape = SeqShape::new(case.t, case.b);
    net.forward_seq(
        &case.x,
        shape,
        &case.state0,
        case.starts.as_deref(),
        &mut cache,
    );
    let mut g = [
        vec![0.0; net.n_params()],
        vec![0.0; case.x.len()],
        vec![0.0; case.state0.len()],
    ];
    let [gp, gx, gs] = &mut g;
    let sink = SeqGrads {
        params: Some(gp),
        inputs: Some(gx),
        state0: Some(gs),
    };
    net.backward_seq(&mut cache, d_out, Some(d_last), bptt, sink)
        .unwrap();
    g
}

/// With truncation at 3 over 8 steps (chunks 0-2, 3-5, 6-7) and a loss on the last chunk only,
/// no gradient reaches the inputs of earlier chunks or the initial state: exactly zero. And the
/// parameter gradient is, to the bit, that of the last chunk run alone from the state the
/// forward carried into it.
fn cut_is_exact<C: Cell>() {
    let case = Case::new::<C>(5, 7, 8, 4, 70, Some(4));
    let (b, h, i_n, s) = (case.b, case.h, case.i, case.s());
    let mut d_out = case.w_out.clone();
    d_out[..6 * b * h].fill(0.0);
    let [gp, gx, gs] = grads::<C>(&case, &d_out, &case.w_last, Some(3));
    assert!(
        gx[..6 * b * i_n].iter().all(|v| *v == 0.0),
        "input gradient crossed a chunk boundary"
    );
    assert!(gx[6 * b * i_n..].iter().any(|v| *v != 0.0));
    assert!(
        gs.iter().all(|v| *v == 0.0),
        "state0 gradient crossed a chunk boundary"
    );
    // The last chunk alone, from the state entering step 6.
    let net = layer::<C>(&case);
    let mut cache = SeqCache::default();
    let head = Case {
        t: 6,
        x: case.x[..6 * b * i_n].to_vec(),
        starts: case.starts.as_ref().map(|v| v[..6 * b].to_vec()),
        ..case.clone()
    };
    net.forward_seq(
        &head.x,
        SeqShape::new(6, b),
        &head.state0,
        head.starts.as_deref(),
        &mut cache,
    );
    let entry = cache.last_state().to_vec();
    assert_eq!(entry.len(), b * s);
    let tail = Case {
        t: 2,
        x: case.x[6 * b * i_n..].to_vec(),
        state0: entry,
        starts: case.starts.as_ref().map(|v| v[6 * b..].to_vec()),
        ..case.clone()
    };
    let [tp, tx, _] = grads::<C>(&tail, &d_out[6 * b * h..], &case.w_last, None);
    assert_eq!(
        bits(&gp),
        bits(&tp),
        "parameter gradient differs from the last chunk's alone"
    );
    assert_eq!(bits(&gx[6 * b * i_n..]), bits(&tx));
}

#[test]
fn gru_truncation_cuts_the_gradient_exactly() {
    cut_is_exact::<GruCell>();
}

#[test]
fn lstm_truncation_cuts_the_gradient_exactly() {
    cut_is_exact::<LstmCell>();
}

/// A start at step 4 for even rows: their outputs from step 4 on are, to the bit, those of a
/// fresh sequence from a zero state; no gradient from losses after the start reaches their
/// earlier inputs (exactly zero), while the odd rows' earlier inputs do get one.
fn start_resets<C: Cell>() {
    let case = Case::new::<C>(4, 6, 7, 5, 80, Some(4));
    let (b, h, i_n) = (case.b, case.h, case.i);
    let net = layer::<C>(&case);
    let mut cache = SeqCache::default();
    let out = net
        .forward_seq(
            &case.x,
            SeqShape::new(7, b),
            &case.state0,
            case.starts.as_deref(),
            &mut cache,
        )
        .to_vec();
    for row in (0..b).step_by(2) {
        let x: Vec<f32> = (4..7)
            .flat_map(|t| case.x[(t * b + row) * i_n..][..i_n].to_vec())
            .collect();
        let mut fresh = SeqCache::default();
        let zero = vec![0.0; net.state_dim()];
        let got = net.forward_seq(&x, SeqShape::new(3, 1), &zero, None, &mut fresh);
        for t in 4..7 {
            assert_eq!(
                bits(&out[(t * b + row) * h..][..h]),
                bits(&got[(t - 4) * h..][..h]),
                "row {row} step {t}"
            );
        }
    }
    let mut d_out = case.w_out.clone();
    d_out[..4 * b * h].fill(0.0);
    let d_last = vec![0.0; case.w_last.len()];
    let [_, gx, gs] = grads::<C>(&case, &d_out, &d_last, None);
    for row in 0..b {
        let before: Vec<f32> = (0..4)
            .flat_map(|t| gx[(t * b + row) * i_n..][..i_n].to_vec())
            .collect();
        let cut = row % 2 == 0;
        assert_eq!(before.iter().all(|v| *v == 0.0), cut, "row {row}");
        let s = net.state_dim();
        // Row 1 starts at step 0 too: its initial state gets no gradient either.
        assert_eq!(
            gs[row * s..(row + 1) * s].iter().all(|v| *v == 0.0),
            cut || row == 1,
            "state0 of row {row}"
        );
    }
}

#[test]
fn a_gru_start_resets_the_state_exactly() {
    start_resets::<GruCell>();
}

#[test]
fn an_lstm_start_resets_the_state_exactly() {
    start_resets::<LstmCell>();
}

/// Acting one step at a time, the whole batch together or one row alone, gives the bits of the
/// batched forward's outputs and final state (the caller zeroes a row's state at its start).
fn steps_match<C: Cell>() {
    for (b, h) in [(10, 16), (3, 5)] {
        let case = Case::new::<C>(9, h, 6, b, 90, Some(2));
        let (i_n, s) = (case.i, case.s());
        let net = layer::<C>(&case);
        let mut cache = SeqCache::default();
        let out = net
            .forward_seq(
                &case.x,
                SeqShape::new(6, b),
                &case.state0,
                case.starts.as_deref(),
                &mut cache,
            )
            .to_vec();
        let starts = case.starts.clone().unwrap();
        let mut all = case.state0.clone();
        let mut one = case.state0.clone();
        let (mut sc, mut sc1) = (StepScratch::default(), StepScratch::default());
        for t in 0..6 {
            for row in 0..b {
                if starts[t * b + row] {
                    all[row * s..(row + 1) * s].fill(0.0);
                    one[row * s..(row + 1) * s].fill(0.0);
                }
            }
            net.step(
                &case.x[t * b * i_n..(t + 1) * b * i_n],
                b,
                &mut all,
                &mut sc,
            );
            for row in 0..b {
                let x = &case.x[(t * b + row) * i_n..][..i_n];
                net.step(x, 1, &mut one[row * s..(row + 1) * s], &mut sc1);
                let want = bits(&out[(t * b + row) * h..][..h]);
                assert_eq!(
                    bits(&all[row * s..row * s + h]),
                    want,
                    "batch, row {row} step {t}"
                );
                assert_eq!(
                    bits(&one[row * s..row * s + h]),
                    want,
                    "alone, row {row} step {t}"
                );
            }
        }
        assert_eq!(bits(&all), bits(cache.last_state()));
        assert_eq!(bits(&one), bits(cache.last_state()));
    }
}

#[test]
fn gru_steps_give_the_bits_of_the_batched_forward() {
    steps_match::<GruCell>();
}

#[test]
fn lstm_steps_give_the_bits_of_the_batched_forward() {
    steps_match::<LstmCell>();
}

#[test]
fn a_bptt_out_of_range_is_refused_naming_it() {
    let case = Case::new::<GruCell>(3, 4, 5, 2, 100, None);
    let net = layer::<GruCell>(&case);
    let mut cache = SeqCache::default();
    net.forward_seq(&case.x, SeqShape::new(5, 2), &case.state0, None, &mut cache);
    for bad in [0, 6] {
        let err = net
            .backward_seq(
                &mut cache,
                &case.w_out,
                None,
                Some(bad),
                SeqGrads::default(),
            )
            .unwrap_err();
        assert_eq!(
            err,
            RnnError::Bptt {
                bptt: bad,
                steps: 5
            }
        );
        let msg = err.to_string();
        assert!(
            msg.contains("`bptt`") && msg.contains(&format!("= {bad}")) && msg.contains("1..=5"),
            "{msg}"
        );
    }
    for ok in [Some(1), Some(5), None] {
        net.backward_seq(&mut cache, &case.w_out, None, ok, SeqGrads::default())
            .unwrap();
    }
    assert_eq!(check_bptt(None, 25), Ok(25));
    assert_eq!(check_bptt(Some(10), 25), Ok(10));
    assert!(check_bptt(Some(0), 25).is_err());
}

/// Parameter gradients add into the buffer (a second backward from the same cache doubles
/// them); the input and state gradients are overwritten.
#[test]
fn parameter_gradients_accumulate() {
    let case = Case::new::<LstmCell>(3, 4, 4, 2, 110, Some(1));
    let net = layer::<LstmCell>(&case);
    let mut cache = SeqCache::default();
    net.forward_seq(
        &case.x,
        SeqShape::new(4, 2),
        &case.state0,
        case.starts.as_deref(),
        &mut cache,
    );
    let mut gp = vec![0.0; net.n_params()];
    let mut gx = vec![7.0; case.x.len()];
    for _ in 0..2 {
        let sink = SeqGrads {
            params: Some(&mut gp),
            inputs: Some(&mut gx),
            state0: None,
        };
        net.backward_seq(&mut cache, &case.w_out, Some(&case.w_last), None, sink)
            .unwrap();
    }
    let [once, x_once, _] = grads::<LstmCell>(&case, &case.w_out, &case.w_last, None);
    for (a, b) in gp.iter().zip(&once) {
        assert_eq!(*a, 2.0 * b);
    }
    assert_eq!(bits(&gx), bits(&x_once));
}

#[test]
fn layout_init_and_checkpoints() {
    let (i, h) = (6, 8);
    let gru = Gru::new(i, h, 1);
    let lay = gru.layout();
    assert_eq!(
        (lay.w_ih.clone(), lay.w_hh.clone()),
        (0..3 * h * i, 3 * h * i..3 * h * (i + h))
    );
    assert_eq!(lay.b_ih.len(), 3 * h);
    assert_eq!(lay.b_hh.end, gru.n_params());
    assert_eq!(
        (gru.state_dim(), Lstm::new(i, h, 1).state_dim()),
        (h, 2 * h)
    );
    assert_eq!(Lstm::new(i, h, 1).n_params(), 4 * h * (i + h + 2));
    let bound = 1.0 / (h as f32).sqrt();
    assert!(gru.params.iter().all(|v| v.abs() <= bound));
    assert_ne!(gru.params, Gru::new(i, h, 2).params);
    // Weights only, and back.
    let json = serde_json::to_string(&gru).unwrap();
    let back: Gru = serde_json::from_str(&json).unwrap();
    assert_eq!(back, gru);
    back.validate().unwrap();
    // A GRU checkpoint is not an LSTM's.
    let wrong: Lstm = serde_json::from_str(&json).unwrap();
    let msg = wrong.validate().unwrap_err();
    assert!(msg.contains("gru") && msg.contains("lstm"), "{msg}");
    let mut short = gru.clone();
    short.params.pop();
    assert!(short.validate().unwrap_err().contains("parameters"));
    let mut nan = gru.clone();
    nan.params[3] = f32::NAN;
    assert!(!nan.is_finite() && nan.validate().is_err());
    // Soft update.
    let mut target = gru.clone();
    let online = Gru::new(i, h, 3);
    target.soft_update(&online, 0.25);
    for ((t, o), g) in target.params.iter().zip(&online.params).zip(&gru.params) {
        assert!((t - (g + 0.25 * (o - g))).abs() < 1e-7);
    }
}

#[test]
#[should_panic(expected = "different number of parameters")]
fn from_params_refuses_a_wrong_length() {
    Gru::from_params(3, 4, vec![0.0; 10]);
}
