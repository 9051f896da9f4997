//! One TD3 update of one team, top to bottom: targets with smoothed target actions, both
//! critics by mean squared error, and every `policy_delay` updates the actor by `-Q1` and the
//! soft target updates.
//!
//! The twin critics are independent of each other once the targets are known, and the actor
//! step reads only the first critic, so the two target forwards, then the two critic steps
//! (or, on a policy step, the first critic's step beside the actor's forward pass, then the
//! actor's step beside the second critic's step) run as the two halves of `rayon::join`. Every random
//! draw happens before the split, each half writes only its own networks and buffers, and every
//! sum is taken in the order of the sequential update: the result is the same bit for bit on
//! one thread or two.

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::{Td3Config, Team};
use crate::adam::Adam;
use crate::character::CharacterSpace;
use crate::nn::{mse_loss, Mlp, MlpCache};

/// Update `team` (whose actor is `actor`) from one minibatch; `index` is this update's number
/// (1-based) for the policy delay. Returns `(critic loss, actor loss if the actor moved)`.
pub(super) fn update(
    team: &mut Team,
    actor: &mut Mlp,
    config: &Td3Config,
    space: Option<&CharacterSpace>,
    gamma: f32,
    index: usize,
    rng: &mut ChaCha8Rng,
) -> (f32, Option<f32>) {
    let bs = config.batch_size;
    let ad = actor.output_dim();
    let Team {
        actor_target,
        critics,
        critic_targets,
        actor_opt,
        critic_opts,
        buffer,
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
    buffer.sample(
        bs,
        rng,
        config.character_input,
        config.relabel,
        space,
        None,
        batch,
    );
    let row = actor.input_dim();
    let qin = row + ad;
    let batch = &*batch;

    // ---- targets: y = r + gamma * not_done * min_k Q'_k(o', pi'(o') + clipped noise)
    // The smoothing noise first, in the order the rows use it; then the target actor on the
    // two halves of the batch side by side (each output row depends on its input row only,
    // and halves of at least two rows take the same matrix-product path as the whole).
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
    let (a_lo, a_hi) = rayon::join(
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
    {
        let [ct1, ct2] = &*critic_targets;
        let [c1, c2] = &mut *cache_q;
        let x = &*xbuf;
        let (qt1, qt2) = rayon::join(|| ct1.forward(x, bs, c1), || ct2.forward(x, bs, c2));
        work.target.clear();
        work.target.extend(
            (0..bs).map(|r| batch.reward[r] + gamma * batch.not_done[r] * qt1[r].min(qt2[r])),
        );
    }

    // ---- critics (the first one followed by the delayed policy step), side by side
    xbuf.clear();
    for r in 0..bs {
        xbuf.extend_from_slice(&batch.obs[r * row..(r + 1) * row]);
        xbuf.extend_from_slice(&batch.action[r * ad..(r + 1) * ad]);
    }
    debug_assert_eq!(xbuf.len(), bs * qin);
    let policy_step = index % config.policy_delay == 0;
    let tau = config.tau;
    let [q1, q2] = critics;
    let [t1, t2] = critic_targets;
    let [o1, o2] = critic_opts;
    let [c1, c2] = cache_q;
    let [g1, g2] = grad_q;
    let [d1, d2] = dbuf;
    let Work {
        target,
        xact,
        dq,
        dx,
        da,
        ..
    } = &mut *work;
    let (x, target) = (&*xbuf, &*target);
    let (l1, aloss, l2) = if policy_step {
        // The actor's forward pass beside the first critic's step, then the actor's step
        // through the updated first critic beside the second critic's step.
        let (l1, ()) = rayon::join(
            || critic_step(q1, o1, x, bs, target, c1, d1, g1),
            || actor_forward(actor, &batch.obs, bs, cache_a, xact),
        );
        let (aloss, l2) = rayon::join(
            || {
                let loss = actor_step(
                    actor,
                    q1,
                    actor_opt,
                    bs,
                    cache_a,
                    c1,
                    ActorWork {
                        xact,
                        dq,
                        dx,
                        da,
                        grad: grad_a,
                    },
                );
                actor_target.soft_update(actor, tau);
                t1.soft_update(q1, tau);
                loss
            },
            || {
                let l2 = critic_step(q2, o2, x, bs, target, c2, d2, g2);
                t2.soft_update(q2, tau);
                l2
            },
        );
        (l1, Some(aloss), l2)
    } else {
        let (l1, l2) = rayon::join(
            || critic_step(q1, o1, x, bs, target, c1, d1, g1),
            || critic_step(q2, o2, x, bs, target, c2, d2, g2),
        );
        (l1, None, l2)
    };
    let mut closs = 0.0;
    closs += l1;
    closs += l2;
    (closs / 2.0, aloss)
}

/// Reusable buffers of the update beyond the ones every team had.
#[derive(Default)]
pub(super) struct Work {
    noise: Vec<f32>,
    cache_half: MlpCache,
    target: Vec<f32>,
    xact: Vec<f32>,
    dq: Vec<f32>,
    dx: Vec<f32>,
    da: Vec<f32>,
}

/// One critic by mean squared error against `target`; returns the loss.
#[allow(clippy::too_many_arguments)]
fn critic_step(
    q: &mut Mlp,
    opt: &mut Adam,
    x: &[f32],
    bs: usize,
    target: &[f32],
    cache: &mut MlpCache,
    d: &mut Vec<f32>,
    grad: &mut [f32],
) -> f32 {
    d.resize(bs, 0.0);
    let y = q.forward(x, bs, cache);
    let loss = mse_loss(y, target, d);
    grad.fill(0.0);
    q.backward(cache, d, Some(grad), None);
    opt.step(&mut q.params, grad);
    loss
}

struct ActorWork<'a> {
    xact: &'a mut Vec<f32>,
    dq: &'a mut Vec<f32>,
    dx: &'a mut Vec<f32>,
    da: &'a mut Vec<f32>,
    grad: &'a mut [f32],
}

/// The actor's forward pass on the batch's observations, and the first critic's input
/// `[o, pi(o)]` from it.
fn actor_forward(actor: &Mlp, obs: &[f32], bs: usize, cache_a: &mut MlpCache, xact: &mut Vec<f32>) {
    let (row, ad) = (actor.input_dim(), actor.output_dim());
    let a = actor.forward(obs, bs, cache_a);
    xact.clear();
    for r in 0..bs {
        xact.extend_from_slice(&obs[r * row..(r + 1) * row]);
        xact.extend_from_slice(&a[r * ad..(r + 1) * ad]);
    }
}

/// The actor by `-mean Q1(o, pi(o))` after [`actor_forward`]; returns the loss.
fn actor_step(
    actor: &mut Mlp,
    q1: &Mlp,
    opt: &mut Adam,
    bs: usize,
    cache_a: &mut MlpCache,
    cache_q: &mut MlpCache,
    w: ActorWork,
) -> f32 {
    let (row, ad) = (actor.input_dim(), actor.output_dim());
    let qin = row + ad;
    let q = q1.forward(w.xact, bs, cache_q);
    let loss = -q.iter().sum::<f32>() / bs as f32;
    w.dq.clear();
    w.dq.resize(bs, -1.0 / bs as f32);
    w.dx.resize(bs * qin, 0.0);
    q1.backward(cache_q, w.dq, None, Some(w.dx));
    w.da.resize(bs * ad, 0.0);
    for r in 0..bs {
        w.da[r * ad..(r + 1) * ad].copy_from_slice(&w.dx[r * qin + row..(r + 1) * qin]);
    }
    w.grad.fill(0.0);
    actor.backward(cache_a, w.da, Some(w.grad), None);
    opt.step(&mut actor.params, w.grad);
    loss
}
