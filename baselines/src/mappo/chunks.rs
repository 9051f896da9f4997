//! The recurrent variant's data chunks (`agent = "rnn"`): every agent trajectory of a team
//! batch cut into chunks of `data_chunk_length` steps with the hidden states entering each (the
//! actor's as the rollout stored them, the critic's from one pass of the collecting critic).
//! (`update.rs` lays a minibatch of chunks out as time-major sequences for the GRUs.)

use super::batch::TeamBatch;
use super::update::TeamOpt;
use crate::rnn::SeqShape;

/// The recurrent critic's values of a team batch: each agent trajectory (`(first row, steps,
/// the actor's stored states)` in `spans`) unrolled from a zero state, giving
/// [`TeamBatch::v_old`], the critic's state entering every step, and the bootstrap value of each
/// trajectory (returned): one more step on its input in `last_in` after the last step, or, where
/// the trajectory has none (`has_last` false: cut by the step cap), the value of its last step
/// (as the MLP critic's value of the last observed input). Cuts the trajectories into data
/// chunks of at most `chunk` steps with the actor's and the critic's states entering each.
pub(super) fn recurrent_values(
    team: &mut TeamOpt,
    b: &mut TeamBatch,
    spans: &[(usize, usize, &[f32])],
    (last_in, has_last): (&[f32], &[bool]),
    chunk: usize,
) -> Vec<f32> {
    let enc = team.critic_rnn.as_ref().expect("a recurrent critic");
    let cin = team.critic_input_dim();
    let (hc, sd) = (enc.hidden(), enc.gru.state_dim());
    b.v_old = vec![0.0; b.n];
    let mut last_v = Vec::with_capacity(spans.len());
    let mut state = Vec::new();
    for (s, &(start, len, h_in)) in spans.iter().enumerate() {
        let x = &b.critic_in[start * cin..(start + len) * cin];
        let v = team
            .seq
            .critic
            .forward(enc, &team.critic, x, SeqShape::new(len, 1), None);
        b.v_old[start..start + len].copy_from_slice(v);
        let states = team.seq.critic.states();
        let ha = h_in.len() / len;
        for c in (0..len).step_by(chunk) {
            b.chunks.push((start + c, chunk.min(len - c)));
            b.actor_h0.extend_from_slice(&h_in[c * ha..(c + 1) * ha]);
            if c == 0 {
                b.critic_h0.resize(b.critic_h0.len() + sd, 0.0);
            } else {
                b.critic_h0
                    .extend_from_slice(&states[(c - 1) * hc..(c - 1) * hc + sd]);
            }
        }
        if !has_last[s] {
            last_v.push(b.v_old[start + len - 1]);
            continue;
        }
        // The bootstrap: one more step from the state after the last one.
        state.clear();
        state.extend_from_slice(&states[(len - 1) * hc..(len - 1) * hc + sd]);
        enc.step(
            &last_in[s * cin..(s + 1) * cin],
            1,
            &mut state,
            &mut team.seq.step,
        );
        last_v.push(team.critic.forward(&state[..hc], 1, &mut team.cache_c)[0]);
    }
    last_v
}
