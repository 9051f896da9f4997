//! Writes the recurrent layers' results on fixed problems to JSON, for
//! `scripts/rnn_torch_reference.py` to recompute with `torch.nn.GRU` / `torch.nn.LSTM` and
//! compare (run by hand; PyTorch is not a dependency):
//!
//! ```text
//! cargo run --release -p eftb-baselines --example rnn_reference -- /tmp/rnn_reference.json
//! python3 scripts/rnn_torch_reference.py /tmp/rnn_reference.json
//! ```
//!
//! Each case holds the weights under PyTorch's names (`weight_ih`, `weight_hh`, `bias_ih`,
//! `bias_hh`, flattened row-major), the inputs (`x`, `T x B x I`), the initial state (`state0`,
//! `B x S`: `h`, or `[h, c]` for the LSTM), the episode starts (`T x B`), the truncation length
//! (`bptt`, null for whole sequences), the loss's weights (`L = sum(out * d_out) + sum(last *
//! d_last)`) and, under `rust`, what this crate computes: the outputs, the final state and
//! every gradient.

use eftb_baselines::rnn::{Cell, GruCell, LstmCell, Recurrent, SeqCache, SeqGrads, SeqShape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

fn rand_vec(rng: &mut ChaCha8Rng, n: usize, lim: f32) -> Vec<f32> {
    (0..n).map(|_| rng.gen_range(-lim..lim)).collect()
}

/// One case: a layer `input -> hidden` (PyTorch's initial range, doubled so that gates
/// saturate somewhat), `steps x batch` inputs, starts at step `steps / 2` in even rows and at
/// step 0 in row 1 when `with_starts`, truncated at `bptt`.
fn case<C: Cell>(
    (input, hidden, steps, batch): (usize, usize, usize, usize),
    with_starts: bool,
    bptt: Option<usize>,
    seed: u64,
) -> Value {
    let mut net = Recurrent::<C>::new(input, hidden, seed);
    for v in &mut net.params {
        *v *= 2.0;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 1);
    let s = net.state_dim();
    let x = rand_vec(&mut rng, steps * batch * input, 1.5);
    let state0 = rand_vec(&mut rng, batch * s, 0.8);
    let d_out = rand_vec(&mut rng, steps * batch * hidden, 1.0);
    let d_last = rand_vec(&mut rng, batch * s, 1.0);
    let starts: Vec<bool> = (0..steps * batch)
        .map(|r| {
            let (t, b) = (r / batch, r % batch);
            with_starts && ((t == steps / 2 && b % 2 == 0) || (t == 0 && b == 1))
        })
        .collect();
    let mut cache = SeqCache::default();
    let shape = SeqShape::new(steps, batch);
    let out = net
        .forward_seq(&x, shape, &state0, Some(&starts), &mut cache)
        .to_vec();
    let last = cache.last_state().to_vec();
    let mut grad = vec![0.0; net.n_params()];
    let mut dx = vec![0.0; x.len()];
    let mut ds = vec![0.0; state0.len()];
    let sink = SeqGrads {
        params: Some(&mut grad),
        inputs: Some(&mut dx),
        state0: Some(&mut ds),
    };
    net.backward_seq(&mut cache, &d_out, Some(&d_last), bptt, sink)
        .expect("bptt in range");
    let lay = net.layout();
    let p = &net.params;
    json!({
        "cell": C::NAME,
        "input": input,
        "hidden": hidden,
        "steps": steps,
        "batch": batch,
        "bptt": bptt,
        "weight_ih": &p[lay.w_ih.clone()],
        "weight_hh": &p[lay.w_hh.clone()],
        "bias_ih": &p[lay.b_ih.clone()],
        "bias_hh": &p[lay.b_hh.clone()],
        "x": x,
        "state0": state0,
        "starts": starts,
        "d_out": d_out,
        "d_last": d_last,
        "rust": {
            "out": out,
            "last": last,
            "d_weight_ih": &grad[lay.w_ih],
            "d_weight_hh": &grad[lay.w_hh],
            "d_bias_ih": &grad[lay.b_ih],
            "d_bias_hh": &grad[lay.b_hh],
            "d_x": dx,
            "d_state0": ds,
        },
    })
}

fn cases<C: Cell>(seed: u64) -> Vec<Value> {
    vec![
        case::<C>((5, 7, 6, 4), false, None, seed),
        case::<C>((5, 7, 6, 4), true, None, seed + 10),
        case::<C>((5, 7, 6, 4), true, Some(4), seed + 20),
        case::<C>((9, 16, 7, 10), true, Some(3), seed + 30),
        case::<C>((1, 3, 1, 1), false, None, seed + 40),
        // The bench's size, fewer steps: the products' blocked paths.
        case::<C>((64, 64, 5, 32), true, Some(2), seed + 50),
    ]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "rnn_reference.json".into());
    let mut all = cases::<GruCell>(1);
    all.extend(cases::<LstmCell>(101));
    let doc = json!({ "cases": all });
    std::fs::write(&path, serde_json::to_string(&doc)?)?;
    println!(
        "wrote {} cases to {path}; now: python3 scripts/rnn_torch_reference.py {path}",
        doc["cases"].as_array().map_or(0, |a| a.len())
    );
    Ok(())
}
