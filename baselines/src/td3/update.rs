//! One TD3 update of one team, top to bottom: targets with smoothed target actions, both
//! critics by mean squared error, and every `policy_delay` updates the actor by `-Q1` and the
//! soft target updates.

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::{Td3Config, Team};
use crate::character::CharacterSpace;
use crate::nn::{mse_loss, Mlp};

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
    team.buffer.sample(
        bs,
        rng,
        config.character_input,
        config.relabel,
        space,
        None,
        &mut team.batch,
    );
    let row = actor.input_dim();
    let qin = row + ad;
    let batch = &team.batch;

    // ---- targets: y = r + gamma * not_done * min_k Q'_k(o', pi'(o') + clipped noise)
    let next_a = team
        .actor_target
        .forward(&batch.next_obs, bs, &mut team.cache_a)
        .to_vec();
    team.xbuf.clear();
    for r in 0..bs {
        team.xbuf
            .extend_from_slice(&batch.next_obs[r * row..(r + 1) * row]);
        for j in 0..ad {
            let n: f32 = StandardNormal.sample(rng);
            let n = (n * config.target_noise)
                .clamp(-config.target_noise_clip, config.target_noise_clip);
            team.xbuf.push((next_a[r * ad + j] + n).clamp(-1.0, 1.0));
        }
    }
    let qt1 = team.critic_targets[0]
        .forward(&team.xbuf, bs, &mut team.cache_q[0])
        .to_vec();
    let qt2 = team.critic_targets[1].forward(&team.xbuf, bs, &mut team.cache_q[1]);
    let target: Vec<f32> = (0..bs)
        .map(|r| batch.reward[r] + gamma * batch.not_done[r] * qt1[r].min(qt2[r]))
        .collect();

    // ---- critics
    team.xbuf.clear();
    for r in 0..bs {
        team.xbuf
            .extend_from_slice(&batch.obs[r * row..(r + 1) * row]);
        team.xbuf
            .extend_from_slice(&batch.action[r * ad..(r + 1) * ad]);
    }
    debug_assert_eq!(team.xbuf.len(), bs * qin);
    let mut closs = 0.0;
    team.dbuf.resize(bs, 0.0);
    for k in 0..2 {
        let q = team.critics[k].forward(&team.xbuf, bs, &mut team.cache_q[k]);
        closs += mse_loss(q, &target, &mut team.dbuf);
        team.grad_q.fill(0.0);
        team.critics[k].backward(
            &mut team.cache_q[k],
            &team.dbuf,
            Some(&mut team.grad_q),
            None,
        );
        team.critic_opts[k].step(&mut team.critics[k].params, &team.grad_q);
    }

    // ---- delayed policy update and soft target updates
    let mut aloss = None;
    if index % config.policy_delay == 0 {
        let a = actor.forward(&batch.obs, bs, &mut team.cache_a).to_vec();
        team.xbuf.clear();
        for r in 0..bs {
            team.xbuf
                .extend_from_slice(&batch.obs[r * row..(r + 1) * row]);
            team.xbuf.extend_from_slice(&a[r * ad..(r + 1) * ad]);
        }
        let q = team.critics[0].forward(&team.xbuf, bs, &mut team.cache_q[0]);
        aloss = Some(-q.iter().sum::<f32>() / bs as f32);
        let dq = vec![-1.0 / bs as f32; bs];
        let mut dx = vec![0.0; bs * qin];
        team.critics[0].backward(&mut team.cache_q[0], &dq, None, Some(&mut dx));
        let mut da = vec![0.0; bs * ad];
        for r in 0..bs {
            da[r * ad..(r + 1) * ad].copy_from_slice(&dx[r * qin + row..(r + 1) * qin]);
        }
        team.grad_a.fill(0.0);
        actor.backward(&mut team.cache_a, &da, Some(&mut team.grad_a), None);
        team.actor_opt.step(&mut actor.params, &team.grad_a);
        let tau = config.tau;
        team.actor_target.soft_update(actor, tau);
        for k in 0..2 {
            team.critic_targets[k].soft_update(&team.critics[k], tau);
        }
    }
    (closs / 2.0, aloss)
}
