#!/usr/bin/env python3
"""Time the same TD3 update as `cargo bench --bench learn` (td3_update_batch128) in PyTorch on CPU.

Sizes: actor 17 -> 64 -> 64 -> 2 (tanh), twin critics 19 -> 64 -> 64 -> 1, batch 128, Adam
lr 5e-4, policy delay 2, target noise 0.2 (clip 0.5), tau 1e-3, gamma 0.99, uniform sampling
from a 10,000-transition buffer with rewards formed from 3 components and the character.

    python3 scripts/bench_td3_torch.py [--threads 1] [--updates 3000]
"""
import argparse
import copy
import time

import torch
import torch.nn as nn


def mlp(i, o, out_act=None):
    layers = [nn.Linear(i, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, o)]
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--updates", type=int, default=3000)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    od, k, ad, bs, n = 14, 3, 2, 128, 10_000
    obs = torch.rand(n, od) * 2 - 1
    nxt = torch.rand(n, od) * 2 - 1
    act = torch.rand(n, ad) * 2 - 1
    comps = torch.rand(n, k)
    chars = torch.rand(n, k)
    fixed = torch.zeros(n)
    done = torch.zeros(n)
    actor = mlp(od + k, ad, nn.Tanh())
    q1, q2 = mlp(od + k + ad, 1), mlp(od + k + ad, 1)
    actor_t, q1_t, q2_t = copy.deepcopy(actor), copy.deepcopy(q1), copy.deepcopy(q2)
    opt_a = torch.optim.Adam(actor.parameters(), lr=5e-4)
    opt_q = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=5e-4)
    gamma, tau = 0.99, 1e-3

    def update(it):
        idx = torch.randint(0, n, (bs,))
        c = chars[idx]
        o = torch.cat([obs[idx], c], 1)
        o2 = torch.cat([nxt[idx], c], 1)
        a = act[idx]
        r = (comps[idx] * c).sum(1) + fixed[idx]
        with torch.no_grad():
            noise = (torch.randn(bs, ad) * 0.2).clamp(-0.5, 0.5)
            a2 = (actor_t(o2) + noise).clamp(-1, 1)
            x2 = torch.cat([o2, a2], 1)
            y = r + gamma * (1 - done[idx]) * torch.min(q1_t(x2), q2_t(x2)).squeeze(1)
        x = torch.cat([o, a], 1)
        lq = ((q1(x).squeeze(1) - y) ** 2).mean() + ((q2(x).squeeze(1) - y) ** 2).mean()
        opt_q.zero_grad()
        lq.backward()
        opt_q.step()
        if it % 2 == 0:
            la = -q1(torch.cat([o, actor(o)], 1)).mean()
            opt_a.zero_grad()
            la.backward()
            opt_a.step()
            with torch.no_grad():
                for net, tgt in ((actor, actor_t), (q1, q1_t), (q2, q2_t)):
                    for p, pt in zip(net.parameters(), tgt.parameters()):
                        pt.mul_(1 - tau).add_(p, alpha=tau)

    for it in range(200):
        update(it)
    t0 = time.perf_counter()
    for it in range(args.updates):
        update(it)
    dt = time.perf_counter() - t0
    print(
        f"torch {torch.__version__} threads={args.threads}: {dt / args.updates * 1e6:.1f} us per TD3 update "
        f"(batch {bs}), {args.updates / dt:.0f} updates/s"
    )


if __name__ == "__main__":
    main()
