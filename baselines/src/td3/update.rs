//! One TD3 update of one team, top to bottom: targets with smoothed target actions, both
//! critics by mean squared error, and every `policy_delay` updates the actor by `-Q1` and the
//! soft target updates.
//!
//! The twin critics are independent of each other once the targets are known, so the target
//! actor (on the two halves of the batch), then the two target critics, then the two critic
//! steps run as the two halves of a join (`pair::join_if_parallel`: rayon's join woke a sleeping
//! worker through the kernel each time); on a policy step the actor's step through the updated
//! first critic follows, on the two halves of the batch side by side, its gradient being the
//! first half's plus the second's. Every random draw happens before a split, each half writes
//! only its own networks and buffers, and every sum is taken in an order fixed by the
//! arithmetic, not by the threads: the result is the same bit for bit on one thread or two.

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::{Td3Config, Team};
use crate::adam::Adam;
use crate::character::CharacterSpace;
use crate::nn::{mse_loss, weighted_mse_loss, Mlp, MlpCache};
use crate::pair::join_if_parallel;
use crate::replay::Batch;

/// Update `team` (whose actor is `actor`) from one minibatch; `index` is this update's number
/// (1-based) for the policy delay, `env_steps` the steps so far (prioritized replay's `beta`
/// schedule). Returns `(critic loss, actor loss if the actor moved)`.
///
/// Under prioritized replay each row's squared TD error is weighted by its importance weight in
/// both critics' losses (RLlib: `mean(weights * 0.5 (td1^2 + td2^2))`), and the sampled slots
/// get the first critic's `|TD error|` before its step as their new priority (RLlib's
/// `td_error` of TD3's twin Q is the first critic's).
#[allow(clippy::too_many_arguments)]
pub(super) fn update(
    team: &mut Team,
    actor: &mut Mlp,
    config: &Td3Config,
    space: Option<&CharacterSpace>,
    gamma: f32,
    index: usize,
    env_steps: usize,
    rng: &mut ChaCha8Rng,
) -> (f32, Option<f32>) {
    let bs = config.batch_size;
    let ad = actor.output_dim();
    sample(team, config, space, env_steps, rng);
    let Team {
        actor_target,
        critics,
        critic_targets,
        actor_opt,
        critic_opts,
        per,
        batch,
        cache_a,
        cache_q,
        grad_a,
        grad_q,
        xbuf,
        dbuf,
        work,
        ..
    } = team;
    let row = actor.input_dim();
    let qin = row + ad;
    let batch = &*batch;
    let h = targets(
        actor_target,
        critic_targets,
        cache_a,
        cache_q,
        xbuf,
        work,
        batch,
        config,
        gamma,
        row,
        ad,
        rng,
    );
    let weights = per.is_some().then_some(&work.weights[..]);

    // ---- critics (the first one followed by the delayed policy step), side by side
    xbuf.clear();
    for r in 0..bs {
        xbuf.extend_from_slice(&batch.obs[r * row..(r + 1) * row]);
        xbuf.extend_from_slice(&batch.action[r * ad..(r + 1) * ad]);
    }
    debug_assert_eq!(xbuf.len(), bs * qin);
    let policy_step = index.is_multiple_of(config.policy_delay);
    let tau = config.tau;
    let [q1, q2] = critics;
    let [t1, t2] = critic_targets;
    let [o1, o2] = critic_opts;
    let [c1, c2] = cache_q;
    let [g1, g2] = grad_q;
    let [d1, d2] = dbuf;
    let (x, target) = (&*xbuf, &*work.target);
    let td1 = &mut work.td;
    let (l1, l2) = join_if_parallel(
        || critic_step(q1, o1, x, bs, target, weights, Some(td1), c1, d1, g1),
        || critic_step(q2, o2, x, bs, target, weights, None, c2, d2, g2),
    );
    if let Some(p) = per {
        p.update(&work.slots, &work.td);
    }
    let aloss = policy_step.then(|| {
        // The actor through the updated first critic, on the two halves of the batch side by
        // side; its gradient is the first half's plus the second's (one thread adds them the
        // same way).
        let (q1, actor_ref) = (&*q1, &*actor);
        let [lo, hi] = &mut work.actor_halves;
        let (obs_lo, obs_hi) = batch.obs.split_at(h * row);
        let (s_lo, s_hi) = join_if_parallel(
            || actor_half(actor_ref, q1, obs_lo, h, bs, lo),
            || (bs > h).then(|| actor_half(actor_ref, q1, obs_hi, bs - h, bs, hi)),
        );
        grad_a.copy_from_slice(&lo.grad);
        if s_hi.is_some() {
            for (g, v) in grad_a.iter_mut().zip(&hi.grad) {
                *g += v;
            }
        }
        actor_opt.step(&mut actor.params, grad_a);
        actor_target.soft_update(actor, tau);
        t1.soft_update(q1, tau);
        t2.soft_update(q2, tau);
        -(s_lo + s_hi.unwrap_or(0.0)) / bs as f32
    });
    let mut closs = 0.0;
    closs += l1;
    closs += l2;
    (closs / 2.0, aloss)
}

/// Draw the minibatch into `team.batch`: uniformly, or by priority into `team.work.slots`
/// with their importance weights in `team.work.weights`.
fn sample(
    team: &mut Team,
    config: &Td3Config,
    space: Option<&CharacterSpace>,
    env_steps: usize,
    rng: &mut ChaCha8Rng,
) {
    let bs = config.batch_size;
    let Team {
        buffer,
        per,
        batch,
        work,
        ..
    } = team;
    match per {
        None => buffer.sample(
            bs,
            rng,
            config.character_input,
            config.relabel,
            space,
            None,
            batch,
        ),
        Some(p) => {
            p.sample(
                bs,
                buffer.len(),
                env_steps,
                rng,
                &mut work.slots,
                &mut work.weights,
            );
            buffer.sample_slots(
                &work.slots,
                rng,
                config.character_input,
                config.relabel,
                space,
                None,
                batch,
            );
        }
    }
}

/// The TD targets `y = r + gamma * not_done * min_k Q'_k(o', pi'(o') + clipped noise)` into
/// `work.target` (`row` the actor's input width, `ad` its output width); returns the size of
/// the batch's first half.
///
/// The smoothing noise is drawn first, in the order the rows use it; then the target actor
/// runs on the two halves of the batch side by side (each output row depends on its input row
/// only, and halves of at least two rows take the same matrix-product path as the whole).
#[allow(clippy::too_many_arguments)]
fn targets(
    actor_target: &Mlp,
    critic_targets: &[Mlp; 2],
    cache_a: &mut MlpCache,
    cache_q: &mut [MlpCache; 2],
    xbuf: &mut Vec<f32>,
    work: &mut Work,
    batch: &Batch,
    config: &Td3Config,
    gamma: f32,
    row: usize,
    ad: usize,
    rng: &mut ChaCha8Rng,
) -> usize {
    let bs = config.batch_size;
    work.noise.clear();
    for _ in 0..bs * ad {
        let n: f32 = StandardNormal.sample(rng);
        work.noise.push(
            (n * config.target_noise).clamp(-config.target_noise_clip, config.target_noise_clip),
        );
    }
    let h = if bs >= 4 { bs / 2 } else { bs };
    let (lo, hi) = batch.next_obs.split_at(h * row);
    let cache_half = &mut work.cache_half;
    let (a_lo, a_hi) = join_if_parallel(
        || actor_target.forward(lo, h, cache_a),
        || (bs > h).then(|| actor_target.forward(hi, bs - h, cache_half)),
    );
    xbuf.clear();
    for r in 0..bs {
        xbuf.extend_from_slice(&batch.next_obs[r * row..(r + 1) * row]);
        let a = if r < h {
            &a_lo[r * ad..(r + 1) * ad]
        } else {
            let a_hi = a_hi.expect("second half");
            &a_hi[(r - h) * ad..(r - h + 1) * ad]
        };
        let noise = &work.noise[r * ad..(r + 1) * ad];
        for (v, n) in a.iter().zip(noise) {
            xbuf.push((v + n).clamp(-1.0, 1.0));
        }
    }
    let [ct1, ct2] = critic_targets;
    let [c1, c2] = cache_q;
    let x = &*xbuf;
    let (qt1, qt2) = join_if_parallel(|| ct1.forward(x, bs, c1), || ct2.forward(x, bs, c2));
    work.target.clear();
    work.target
        .extend((0..bs).map(|r| batch.reward[r] + gamma * batch.not_done[r] * qt1[r].min(qt2[r])));
    h
}

/// Reusable buffers of the update beyond the ones every team had.
#[derive(Default)]
pub(super) struct Work {
    noise: Vec<f32>,
    cache_half: MlpCache,
    target: Vec<f32>,
    actor_halves: [ActorHalf; 2],
    /// Prioritized replay: the sampled slots, their importance weights, and the first
    /// critic's `|TD error|` of each row.
    slots: Vec<usize>,
    weights: Vec<f32>,
    td: Vec<f32>,
}

/// One critic by mean squared error against `target` (weighted per row by `weights` under
/// prioritized replay); returns the loss. `td`, when given, receives each row's `|y - target|`
/// before the step.
#[allow(clippy::too_many_arguments)]
fn critic_step(
    q: &mut Mlp,
    opt: &mut Adam,
    x: &[f32],
    bs: usize,
    target: &[f32],
    weights: Option<&[f32]>,
    td: Option<&mut Vec<f32>>,
    cache: &mut MlpCache,
    d: &mut Vec<f32>,
    grad: &mut [f32],
) -> f32 {
    d.resize(bs, 0.0);
    let y = q.forward(x, bs, cache);
    if let Some(td) = td {
        td.clear();
        td.extend(y.iter().zip(target).map(|(a, b)| (a - b).abs()));
    }
    let loss = match weights {
        None => mse_loss(y, target, d),
        Some(w) => weighted_mse_loss(y, target, w, d),
    };
    grad.fill(0.0);
    q.backward(cache, d, Some(grad), None);
    opt.step(&mut q.params, grad);
    loss
}

/// Buffers of one half of the batch in the actor's step.
#[derive(Default)]
pub(super) struct ActorHalf {
    cache_a: MlpCache,
    cache_q: MlpCache,
    xact: Vec<f32>,
    dq: Vec<f32>,
    dx: Vec<f32>,
    da: Vec<f32>,
    grad: Vec<f32>,
}

/// The gradient of `-sum Q1(o, pi(o)) / bs` over `rows` observations (part of a batch of `bs`)
/// with respect to the actor's parameters, into `w.grad`; returns `sum Q1(o, pi(o))`.
fn actor_half(
    actor: &Mlp,
    q1: &Mlp,
    obs: &[f32],
    rows: usize,
    bs: usize,
    w: &mut ActorHalf,
) -> f32 {
    let (row, ad) = (actor.input_dim(), actor.output_dim());
    let qin = row + ad;
    let a = actor.forward(obs, rows, &mut w.cache_a);
    w.xact.clear();
    for r in 0..rows {
        w.xact.extend_from_slice(&obs[r * row..(r + 1) * row]);
        w.xact.extend_from_slice(&a[r * ad..(r + 1) * ad]);
    }
    let q = q1.forward(&w.xact, rows, &mut w.cache_q);
    let qsum = q.iter().sum::<f32>();
    w.dq.clear();
    w.dq.resize(rows, -1.0 / bs as f32);
    w.dx.resize(rows * qin, 0.0);
    q1.backward(&mut w.cache_q, &w.dq, None, Some(&mut w.dx));
    w.da.resize(rows * ad, 0.0);
    for r in 0..rows {
        w.da[r * ad..(r + 1) * ad].copy_from_slice(&w.dx[r * qin + row..(r + 1) * qin]);
    }
    w.grad.clear();
    w.grad.resize(actor.n_params(), 0.0);
    actor.backward(&mut w.cache_a, &w.da, Some(&mut w.grad), None);
    qsum
}
