#!/usr/bin/env python3
"""SMAX steps per second at batch size 1 (what the bridge does: one jitted step per call) and at
batch size B (B copies stepped in one `vmap`ped, jitted call).

    .venv/bin/python scripts/bench_smax.py                 # smax/2s3z, B = 1 and 64
    .venv/bin/python scripts/bench_smax.py --map 6h_vs_8z --batch 1 16 64 256

It loads the bridge's own SMAX kernel (envs/python/src/smax.py), so both paths run the same
jitted function (reset, SMAX's step against its heuristic enemy, the masks, observations,
world state and reward parts packed into one float32 vector per copy) and both bring the results
back to the host, as a learner needs them. Actions are uniform among the available ones, drawn on
the host from the masks just returned (as an agent acting on them would), episodes reset when they
end. Time is measured on the process CPU clock (every thread XLA uses) and on the wall clock,
after a warm-up that compiles; each figure is the median of --rounds rounds.
"""

import argparse
import importlib.util
import os
import statistics
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def load_smax():
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    path = os.path.join(HERE, "..", "envs", "python", "src", "smax.py")
    spec = importlib.util.spec_from_file_location("eftb_smax", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def random_actions(rng, masks):
    """One uniform available action per row of `masks` (rows x actions, bool)."""
    u = rng.random(masks.shape) * masks
    return u.argmax(axis=-1).astype(np.int32)


def bench(smax, map_name, batch, steps, rounds):
    adapter = smax.SmaxAdapter(f"smax/{map_name}", map_name, {})
    k = adapter.kernel
    jax = smax._jax()["jax"]
    n, a = k.n, k.n_actions
    cuts = k.cuts
    rng = np.random.default_rng(0)
    if batch == 1:
        reset, step = k.reset, k.step
        keys = smax.seed_key(0)
    else:
        reset, step = k.batched()
        keys = np.stack([smax.seed_key(s) for s in range(batch)])
    key, state, out = reset(keys)
    out = np.asarray(out).reshape(batch, -1)

    def one_round(count):
        nonlocal key, state, out
        done_eps = 0
        for _ in range(count):
            masks = np.split(out, cuts, axis=1)[2].reshape(batch, n, a) > 0.5
            acts = random_actions(rng, masks)
            key, state, out = step(key, state, acts if batch > 1 else acts[0])
            out = np.asarray(out).reshape(batch, -1)
            done = out[:, -1] > 0.5
            if done.any():
                # Reset the finished copies (all copies at B = 1): a reset of every copy, then
                # keep the fresh state where a copy finished (as a vectorised runner would).
                done_eps += int(done.sum())
                if batch == 1:
                    key, state, out = reset(key)
                    out = np.asarray(out).reshape(1, -1)
                else:
                    k2, s2, o2 = reset(np.asarray(key))
                    sel = lambda x, y: jax.numpy.where(
                        done.reshape((-1,) + (1,) * (x.ndim - 1)), x, y)
                    state = jax.tree.map(sel, s2, state)
                    key = sel(k2, key)
                    out = np.where(done[:, None], np.asarray(o2).reshape(batch, -1), out)
        return done_eps

    one_round(max(5, steps // 10))  # warm-up: compiles reset and step
    cpu, wall, eps = [], [], 0
    for _ in range(rounds):
        c0, w0 = time.process_time(), time.perf_counter()
        eps += one_round(steps)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    env_steps = steps * batch
    return {
        "cpu": env_steps / statistics.median(cpu),
        "wall": env_steps / statistics.median(wall),
        "episodes": eps,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--map", default="2s3z")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 64])
    p.add_argument("--steps", type=int, default=300, help="calls per round")
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args()
    smax = load_smax()
    print(f"map {args.map}; {args.steps} calls x {args.rounds} rounds per batch size; "
          f"load average {os.getloadavg()[0]:.2f}")
    print("batch  env-steps/s (CPU clock)  env-steps/s (wall)  episodes")
    for b in args.batch:
        r = bench(smax, args.map, b, args.steps, args.rounds)
        print(f"{b:5d}  {r['cpu']:23.0f}  {r['wall']:18.0f}  {r['episodes']:8d}")


if __name__ == "__main__":
    main()
