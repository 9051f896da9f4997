//! The PPO update of one team, top to bottom: value normalisation, advantage normalisation,
//! then `epochs` passes over shuffled minibatches, each one clipped-surrogate actor step (with the
//! entropy bonus) and one clipped Huber value step, gradients norm-clipped per network.

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::batch::{TeamBatch, ValueNorm};
use super::bufs::{Reuse, StepBufs};
use super::config::MappoConfig;
use super::dist::{backprop, log_prob, PpoActor};
use crate::adam::Adam;
use crate::nn::{clip_grad_norm, Mlp, MlpCache};
use crate::rnn::{BackBuffers, EncoderAdam, RnnEncoder, SeqPass, SeqShape, StepBuffers};

/// The optimisation state of one team besides its actor.
#[derive(Clone, Debug)]
pub struct TeamOpt {
    /// The team's value network (outputs in [`ValueNorm`]'s normalised space); with
    /// [`TeamOpt::critic_rnn`], its output layer.
    pub critic: Mlp,
    /// The recurrent critic's fc layers and GRU (`agent = "rnn"`).
    pub critic_rnn: Option<RnnEncoder>,
    /// Adam over the recurrent actor's encoder (`agent = "rnn"`).
    pub actor_rnn_opt: Option<EncoderAdam>,
    /// Adam over the recurrent critic's encoder (`agent = "rnn"`).
    pub critic_rnn_opt: Option<EncoderAdam>,
    /// Adam over the actor's network parameters.
    pub actor_opt: Adam,
    /// Adam over the Gaussian's state-independent log-std (one per continuous dimension).
    pub log_std_opt: Adam,
    /// Adam over the critic's parameters.
    pub critic_opt: Adam,
    /// Running statistics of the team's value targets.
    pub vnorm: ValueNorm,
    /// The actor's activations of the current minibatch.
    pub cache_a: MlpCache,
    /// The critic's activations of the current minibatch (and of batch building).
    pub cache_c: MlpCache,
    /// The recurrent networks' passes (`agent = "rnn"`).
    pub seq: SeqBuffers,
    /// The update's buffers, kept for the next one.
    pub(crate) reuse: Reuse,
}

impl TeamOpt {
    /// Width of the critic's input (`[s, id]` or `[o, id]`), MLP or recurrent.
    pub fn critic_input_dim(&self) -> usize {
        self.critic_rnn
            .as_ref()
            .map_or(self.critic.input_dim(), |e| e.fc.input_dim())
    }
}

/// The recurrent actor's and critic's sequence passes of the current minibatch, and the
/// buffers of their backward passes and of single steps.
#[derive(Clone, Debug, Default)]
pub struct SeqBuffers {
    /// The actor's pass.
    pub actor: SeqPass,
    /// The critic's pass.
    pub critic: SeqPass,
    /// Backward buffers, shared by both.
    pub back: BackBuffers,
    /// One-step buffers (a bootstrap value).
    pub step: StepBuffers,
}

/// One minibatch laid out for the networks: `rows[b]` is the batch row of network row `b`
/// (`None`: padding of a chunk shorter than the longest, with no loss); for recurrent networks
/// the rows are time-major sequences (`shape`) entering from the stored states `h0_actor` and
/// `h0_critic` (`B x H` each).
struct Minibatch<'a> {
    rows: &'a [Option<usize>],
    valid: usize,
    shape: Option<SeqShape>,
    h0_actor: &'a [f32],
    h0_critic: &'a [f32],
}

/// Means over one team's minibatch updates.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    /// Sum of the clipped surrogate losses (entropy bonus excluded).
    pub actor_loss: f64,
    /// Sum of the value losses (`value_coef` included).
    pub critic_loss: f64,
    /// Sum of the minibatch mean entropies.
    pub entropy: f64,
    /// Sum of the minibatch mean KL estimates `(r - 1) - ln r`.
    pub approx_kl: f64,
    /// Sum of the fractions of rows whose ratio left `[1 - clip, 1 + clip]`.
    pub clip_fraction: f64,
    /// Sum of the actor's gradient norms before clipping.
    pub actor_grad_norm: f64,
    /// Sum of the critic's gradient norms before clipping.
    pub critic_grad_norm: f64,
    /// Minibatch updates summed (divide by it for the means).
    pub n: usize,
}

/// Which quantity of which minibatch update went non-finite.
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    /// The quantity and where, e.g. `actor_loss in update 7 (epoch 2, minibatch 0)`.
    pub what: String,
    /// The offending value (NaN or infinite).
    pub value: f32,
}

/// Rows ahead of the current one whose per-row data the minibatch loops prefetch: the rows are
/// a shuffled order over a batch of millions of agent steps, so each row's mask, draw,
/// log-probability and advantage is a cache miss (13 % of MAPPO's samples on the ring) unless
/// asked for early.
const AHEAD: usize = 16;

/// Ask the CPU to bring `s[i]`'s cache line in (a hint: nothing is read, nothing changes; no-op
/// past the end or off x86-64).
#[inline(always)]
fn prefetch<T>(s: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if i < s.len() {
        // SAFETY: `i` is in bounds; a prefetch reads nothing and cannot fault.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                s.as_ptr().add(i) as *const i8
            )
        };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (s, i);
}

/// [`prefetch`] what the actor step reads of batch row `ahead` (a minibatch row [`AHEAD`] on,
/// if any and not padding): its mask, draw, choice, log-probability and advantage.
#[inline(always)]
fn prefetch_actor_row(batch: &TeamBatch, ahead: Option<&Option<usize>>, nc: usize, cd: usize) {
    let Some(&Some(r)) = ahead else { return };
    prefetch(&batch.mask, r * nc);
    prefetch(&batch.u, r * cd);
    prefetch(&batch.k, r);
    prefetch(&batch.logp, r);
    prefetch(&batch.adv, r);
}

/// [`prefetch`] every 64-byte line of `s[start..start + len]`.
#[inline(always)]
fn prefetch_span(s: &[f32], start: usize, len: usize) {
    for i in (start..start + len).step_by(16) {
        prefetch(s, i);
    }
    prefetch(s, start + len.saturating_sub(1));
}

fn huber(e: f32, delta: Option<f32>) -> (f32, f32) {
    match delta {
        Some(d) if e.abs() > d => (d * (e.abs() - 0.5 * d), d * e.signum()),
        Some(_) => (0.5 * e * e, e),
        None => (e * e, 2.0 * e),
    }
}

/// Targets in the critic's normalised space (after folding `batch.ret` into the value
/// normaliser), and the batch's advantages normalised in place (`adv_norm`, more than one row).
fn prepare(team: &mut TeamOpt, batch: &mut TeamBatch, cfg: &MappoConfig) -> Vec<f32> {
    let n = batch.n;
    team.vnorm.update(&batch.ret);
    let targets: Vec<f32> = batch.ret.iter().map(|&r| team.vnorm.normalise(r)).collect();
    if cfg.adv_norm && n > 1 {
        let m = batch.adv.iter().sum::<f32>() / n as f32;
        let var = batch.adv.iter().map(|a| (a - m) * (a - m)).sum::<f32>() / (n - 1) as f32;
        let s = var.sqrt() + 1e-5;
        for a in batch.adv.iter_mut() {
            *a = (*a - m) / s;
        }
    }
    targets
}

/// What one minibatch's actor step measured: the surrogate loss, the sums of entropy and of
/// the KL estimate over its rows, the rows clipped and the gradient norm before clipping.
struct ActorStep {
    surr: f32,
    ent: f64,
    kl: f64,
    clipped: usize,
    grad_norm: f32,
}

/// One minibatch's actor step: the clipped surrogate minus the entropy bonus over the rows of
/// `mini` (inputs `xa`), backward, norm clip and Adam on the network, the log-std and a recurrent
/// encoder (`grad_a` holds all three: network, log-std, encoder). `fault` makes the loss NaN;
/// `name` says where a fault happened.
#[allow(clippy::too_many_arguments)]
fn actor_step(
    team: &mut TeamOpt,
    actor: &mut PpoActor,
    batch: &TeamBatch,
    cfg: &MappoConfig,
    mini: &Minibatch,
    xa: &[f32],
    grad_a: &mut [f32],
    bufs: &mut StepBufs,
    fault: bool,
    name: &dyn Fn(&str) -> String,
) -> Result<ActorStep, Fault> {
    let mb = mini.valid;
    let bf = mb as f32;
    let (cd, nc, od) = (actor.cont_dim(), actor.n_choices(), actor.out_dim());
    let na = actor.actor.n_params();
    let StepBufs {
        out, d_out, probs, ..
    } = bufs;
    out.clear();
    out.extend_from_slice(match (&actor.rnn, mini.shape) {
        (Some(enc), Some(shape)) => {
            team.seq
                .actor
                .forward(enc, &actor.actor, xa, shape, Some(mini.h0_actor))
        }
        _ => actor.actor.forward(xa, mini.rows.len(), &mut team.cache_a),
    });
    d_out.clear();
    d_out.resize(mini.rows.len() * od, 0.0);
    grad_a.fill(0.0);
    let (mut surr, mut ent, mut kl, mut clipped) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for (b, r) in mini.rows.iter().enumerate() {
        prefetch_actor_row(batch, mini.rows.get(b + AHEAD), nc, cd);
        let Some(r) = *r else { continue };
        let row = &out[b * od..(b + 1) * od];
        let mask = &batch.mask[r * nc..(r + 1) * nc];
        let u = &batch.u[r * cd..(r + 1) * cd];
        let k = (nc > 0).then(|| batch.k[r]);
        let lp = log_prob(row, &actor.log_std, mask, u, k);
        let ratio = (lp - batch.logp[r]).exp();
        let a = batch.adv[r];
        let s1 = ratio * a;
        let s2 = ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip) * a;
        surr -= s1.min(s2) as f64;
        // d(-min(s1, s2))/d logp: -ratio A on the unclipped branch, 0 on the clipped one.
        let dlp = if s1 <= s2 { -s1 } else { 0.0 };
        let dls = &mut grad_a[na..na + cd];
        let (_, h) = backprop(
            row,
            &actor.log_std,
            mask,
            u,
            k,
            dlp / bf,
            -cfg.entropy_coef / bf,
            &mut d_out[b * od..(b + 1) * od],
            dls,
            probs,
        );
        ent += h as f64;
        kl += ((ratio - 1.0) - (lp - batch.logp[r])) as f64;
        clipped += usize::from((ratio - 1.0).abs() > cfg.clip);
    }
    let mut surr = (surr / mb as f64) as f32;
    if fault {
        surr = f32::NAN;
    }
    if !surr.is_finite() {
        return Err(Fault {
            what: name("actor_loss"),
            value: surr,
        });
    }
    let (g_net, g_rest) = grad_a.split_at_mut(na);
    match (&actor.rnn, mini.shape) {
        (Some(enc), Some(_)) => {
            let g_enc = &mut g_rest[cd..];
            let seq = &mut team.seq;
            seq.actor
                .backward(enc, &actor.actor, d_out, g_net, g_enc, &mut seq.back);
        }
        _ => actor
            .actor
            .backward(&mut team.cache_a, d_out, Some(g_net), None),
    }
    let gn_a = clip_grad_norm(grad_a, cfg.max_grad_norm);
    if !gn_a.is_finite() {
        return Err(Fault {
            what: name("actor gradient norm"),
            value: gn_a,
        });
    }
    team.actor_opt.step(&mut actor.actor.params, &grad_a[..na]);
    team.log_std_opt
        .step(&mut actor.log_std, &grad_a[na..na + cd]);
    if let (Some(enc), Some(opt)) = (&mut actor.rnn, &mut team.actor_rnn_opt) {
        opt.step(enc, &grad_a[na + cd..]);
    }
    if let Some(v) = actor.log_std.iter().find(|v| !v.is_finite()) {
        return Err(Fault {
            what: name("log_std"),
            value: *v,
        });
    }
    if let Some(value) = non_finite(&actor.actor, actor.rnn.as_ref()) {
        return Err(Fault {
            what: name("actor parameters"),
            value,
        });
    }
    Ok(ActorStep {
        surr,
        ent,
        kl,
        clipped,
        grad_norm: gn_a,
    })
}

/// One minibatch's critic step: the (clipped) Huber loss of the values of the rows of `mini`
/// (inputs `xc`) toward the normalised `targets`, backward, norm clip and Adam (`grad_c`: the
/// network, then a recurrent encoder). Returns the loss (`value_coef` included) and the gradient
/// norm before clipping; `name` says where a fault happened.
#[allow(clippy::too_many_arguments)]
fn critic_step(
    team: &mut TeamOpt,
    batch: &TeamBatch,
    cfg: &MappoConfig,
    targets: &[f32],
    mini: &Minibatch,
    xc: &[f32],
    grad_c: &mut [f32],
    bufs: &mut StepBufs,
    name: &dyn Fn(&str) -> String,
) -> Result<(f32, f32), Fault> {
    let mb = mini.valid;
    let bf = mb as f32;
    let StepBufs { v, dv, .. } = bufs;
    v.clear();
    v.extend_from_slice(match (&team.critic_rnn, mini.shape) {
        (Some(enc), Some(shape)) => {
            team.seq
                .critic
                .forward(enc, &team.critic, xc, shape, Some(mini.h0_critic))
        }
        _ => team.critic.forward(xc, mini.rows.len(), &mut team.cache_c),
    });
    dv.clear();
    dv.resize(mini.rows.len(), 0.0);
    let mut vloss = 0.0f64;
    for (b, r) in mini.rows.iter().enumerate() {
        if let Some(&Some(ahead)) = mini.rows.get(b + AHEAD) {
            prefetch(targets, ahead);
            prefetch(&batch.v_old, ahead);
        }
        let Some(r) = *r else { continue };
        let (l, g) = huber(targets[r] - v[b], cfg.huber_delta);
        let (l, g) = match cfg.value_clip {
            Some(c) => {
                let moved = v[b] - batch.v_old[r];
                let vc = batch.v_old[r] + moved.clamp(-c, c);
                let (lc, gc) = huber(targets[r] - vc, cfg.huber_delta);
                // max(original, clipped); the clipped branch has no gradient once clipped.
                if lc > l {
                    (lc, if moved.abs() < c { gc } else { 0.0 })
                } else {
                    (l, g)
                }
            }
            None => (l, g),
        };
        vloss += l as f64;
        dv[b] = -cfg.value_coef * g / bf;
    }
    let vloss = (cfg.value_coef as f64 * vloss / mb as f64) as f32;
    if !vloss.is_finite() {
        return Err(Fault {
            what: name("critic_loss"),
            value: vloss,
        });
    }
    grad_c.fill(0.0);
    let nc = team.critic.n_params();
    let (g_net, g_enc) = grad_c.split_at_mut(nc);
    match (&team.critic_rnn, mini.shape) {
        (Some(enc), Some(_)) => {
            let seq = &mut team.seq;
            seq.critic
                .backward(enc, &team.critic, dv, g_net, g_enc, &mut seq.back);
        }
        _ => team
            .critic
            .backward(&mut team.cache_c, dv, Some(g_net), None),
    }
    let gn_c = clip_grad_norm(grad_c, cfg.max_grad_norm);
    if !gn_c.is_finite() {
        return Err(Fault {
            what: name("critic gradient norm"),
            value: gn_c,
        });
    }
    team.critic_opt.step(&mut team.critic.params, &grad_c[..nc]);
    if let (Some(enc), Some(opt)) = (&mut team.critic_rnn, &mut team.critic_rnn_opt) {
        opt.step(enc, &grad_c[nc..]);
    }
    if let Some(value) = non_finite(&team.critic, team.critic_rnn.as_ref()) {
        return Err(Fault {
            what: name("critic parameters"),
            value,
        });
    }
    Ok((vloss, gn_c))
}

/// The first non-finite parameter of a network and its recurrent encoder, if any.
fn non_finite(net: &Mlp, enc: Option<&RnnEncoder>) -> Option<f32> {
    let enc = enc
        .into_iter()
        .flat_map(|e| e.fc.params.iter().chain(&e.gru.params));
    net.params
        .iter()
        .chain(enc)
        .find(|v| !v.is_finite())
        .copied()
}

/// All minibatch updates of one team on `batch`, `count` minibatches of `mb` samples per epoch
/// ([`MappoConfig::split`]: agent steps; [`MappoConfig::split_chunks`] for a recurrent actor:
/// data chunks). `first_update` numbers the updates (for error messages); `fault_at` makes that
/// update's actor loss NaN (the tests' fault injection).
#[allow(clippy::too_many_arguments)]
pub fn update_team(
    team: &mut TeamOpt,
    actor: &mut PpoActor,
    batch: &mut TeamBatch,
    cfg: &MappoConfig,
    rng: &mut ChaCha8Rng,
    (mb, count): (usize, usize),
    first_update: usize,
    fault_at: Option<usize>,
) -> Result<Stats, Fault> {
    let recurrent = actor.rnn.is_some();
    // Targets in the critic's normalised space; advantages normalised over the batch.
    let targets = prepare(team, batch, cfg);
    let batch = &*batch;
    let (ain, cin, cd) = (actor.input_dim(), team.critic_input_dim(), actor.cont_dim());
    let na = actor.actor.n_params() + actor.rnn.as_ref().map_or(0, RnnEncoder::n_params);
    let nc = team.critic.n_params() + team.critic_rnn.as_ref().map_or(0, RnnEncoder::n_params);
    // Shuffled units: agent steps, or a recurrent actor's data chunks.
    let units = if recurrent {
        batch.chunks.len()
    } else {
        batch.n
    };
    let mut order: Vec<usize> = (0..units).collect();
    let mut stats = Stats::default();
    let mut reuse = std::mem::take(&mut team.reuse);
    let Reuse {
        xa,
        xc,
        rows,
        h0a,
        h0c,
        bufs,
        ..
    } = &mut reuse;
    let mut grad_a = vec![0.0f32; na + cd];
    let mut grad_c = vec![0.0f32; nc];
    let mut update = first_update;
    for epoch in 0..cfg.epochs {
        order.shuffle(rng);
        for m in 0..count {
            update += 1;
            let picked = &order[m * mb..(m + 1) * mb];
            let shape = if recurrent {
                Some(lay_out_chunks(batch, picked, rows, h0a, h0c))
            } else {
                rows.clear();
                rows.extend(picked.iter().map(|&r| Some(r)));
                None
            };
            xa.clear();
            xc.clear();
            for (b, r) in rows.iter().enumerate() {
                if let Some(&Some(ahead)) = rows.get(b + AHEAD) {
                    prefetch_span(&batch.actor_in, ahead * ain, ain);
                    prefetch_span(&batch.critic_in, ahead * cin, cin);
                }
                match *r {
                    Some(r) => {
                        xa.extend_from_slice(&batch.actor_in[r * ain..(r + 1) * ain]);
                        xc.extend_from_slice(&batch.critic_in[r * cin..(r + 1) * cin]);
                    }
                    None => {
                        xa.resize(xa.len() + ain, 0.0);
                        xc.resize(xc.len() + cin, 0.0);
                    }
                }
            }
            let mini = Minibatch {
                rows,
                valid: rows.iter().flatten().count(),
                shape,
                h0_actor: h0a,
                h0_critic: h0c,
            };
            let name =
                |what: &str| format!("{what} in update {update} (epoch {epoch}, minibatch {m})");

            // ---- actor: clipped surrogate minus the entropy bonus ----
            let fault = fault_at == Some(update);
            let a = actor_step(
                team,
                actor,
                batch,
                cfg,
                &mini,
                xa,
                &mut grad_a,
                bufs,
                fault,
                &name,
            )?;

            // ---- critic: (clipped) Huber loss toward the normalised targets ----
            let (vloss, gn_c) = critic_step(
                team,
                batch,
                cfg,
                &targets,
                &mini,
                xc,
                &mut grad_c,
                bufs,
                &name,
            )?;

            let mbf = mini.valid as f64;
            stats.actor_loss += a.surr as f64;
            stats.critic_loss += vloss as f64;
            stats.entropy += a.ent / mbf;
            stats.approx_kl += a.kl / mbf;
            stats.clip_fraction += a.clipped as f64 / mbf;
            stats.actor_grad_norm += a.grad_norm as f64;
            stats.critic_grad_norm += gn_c as f64;
            stats.n += 1;
        }
    }
    team.reuse = reuse;
    Ok(stats)
}

/// Lay the data chunks `picked` out as time-major sequences, as long as the longest of them:
/// `rows[t * B + b]` is the batch row of chunk `b`'s step `t` (`None` past its end), and
/// `h0_actor`, `h0_critic` the stored states entering each chunk (`B x H`).
fn lay_out_chunks(
    batch: &TeamBatch,
    picked: &[usize],
    rows: &mut Vec<Option<usize>>,
    h0_actor: &mut Vec<f32>,
    h0_critic: &mut Vec<f32>,
) -> SeqShape {
    let steps = picked.iter().map(|&c| batch.chunks[c].1).max().unwrap_or(0);
    let bn = picked.len();
    rows.clear();
    for t in 0..steps {
        for &c in picked {
            let (start, len) = batch.chunks[c];
            rows.push((t < len).then_some(start + t));
        }
    }
    let n = batch.chunks.len();
    let (ha, hc) = (batch.actor_h0.len() / n, batch.critic_h0.len() / n);
    h0_actor.clear();
    h0_critic.clear();
    for &c in picked {
        h0_actor.extend_from_slice(&batch.actor_h0[c * ha..(c + 1) * ha]);
        h0_critic.extend_from_slice(&batch.critic_h0[c * hc..(c + 1) * hc]);
    }
    SeqShape::new(steps, bn)
}
