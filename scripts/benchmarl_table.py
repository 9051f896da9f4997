#!/usr/bin/env python3
"""Markdown table of the BenchMARL result JSONs (results/benchmarl/*.json) for the README.

    python3 scripts/benchmarl_table.py results/benchmarl/*.json
"""
import json
import sys


def hparams(d):
    h = d["hyperparameters"]
    e, a, m = h["experiment"], h["algorithm"], h["model"]
    on = d["algo"] in ("mappo", "ippo")
    act = m["activation_class"].rsplit(".", 1)[-1]
    s = [f"lr {e['lr']:g}", f"adam eps {e['adam_eps']:g}", f"gamma {e['gamma']:g}",
         f"MLP {m['num_cells']} {act}", f"clip-grad {'norm' if e['clip_grad_norm'] else 'value'} {e['clip_grad_val']}"]
    if on:
        s += [f"{e['on_policy_collected_frames_per_batch']} frames/batch ({e['on_policy_n_envs_per_worker']} envs)",
              f"{e['on_policy_n_minibatch_iters']} iters x {-(-e['on_policy_collected_frames_per_batch'] // e['on_policy_minibatch_size'])} "
              f"minibatches of {e['on_policy_minibatch_size']} per batch",
              f"clip {a['clip_epsilon']}", f"entropy {a['entropy_coef']}", f"lambda {a['lmbda']}",
              f"critic coef {a['critic_coef']}"]
    else:
        s += [f"{e['off_policy_collected_frames_per_batch']} frames/batch ({e['off_policy_n_envs_per_worker']} envs)",
              f"{e['off_policy_n_optimizer_steps']} steps x batch {e['off_policy_train_batch_size']}",
              f"memory {e['off_policy_memory_size']}",
              (f"polyak tau {e['polyak_tau']}" if e["soft_target_update"]
               else f"hard target every {e['hard_target_update_frequency']} steps"),
              f"eps/sigma {e['exploration_eps_init']} -> {e['exploration_eps_end']} over "
              f"{e['exploration_anneal_frames'] if e['exploration_anneal_frames'] is not None else e['max_n_frames'] // 3} frames"]
        if "mixing_embed_dim" in a:
            s.append(f"mixer embed {a['mixing_embed_dim']}")
    if "share_param_critic" in a:
        s.append(f"shared critic {a['share_param_critic']}")
    s.append(f"shared policy {e['share_policy_params']}")
    s.append("continuous" if d["continuous_actions"] else "discrete")
    return "; ".join(s)


rows = [json.load(open(p)) for p in sys.argv[1:]]
rows.sort(key=lambda d: (d["algo"], d["frames"], d["seed"]))
print("| algo | frames | seed | frames/s (wall) | frames per CPU-s | load avg (1 min, start) | per-agent return, 95% CI | agent 0 | eval episodes | hyperparameters |")
print("|---|---|---|---|---|---|---|---|---|---|")
for d in rows:
    e = d["eval"]
    lo, hi = e["return_per_agent_ci95"]
    print(f"| {d['algo']} | {d['frames']} | {d['seed']} | {d['frames_per_s']:.1f} | {d['frames_per_cpu_s']:.1f} | "
          f"{d['machine']['loadavg_start_end'][0][0]:.1f} | {e['return_per_agent_mean']:.2f} [{lo:.2f}, {hi:.2f}] | "
          f"{e['focal_agent0_return_mean']:.2f} | {e['episodes']} | {hparams(d)} |")
