"""JaxMARL's own IPPO (baselines/IPPO/ippo_ff_mpe.py, its ippo_ff_mpe.yaml) on
MPE_simple_spread_v3, timed: the jit compile separately from the training run.

Unchanged but for the budget and the platform: TOTAL_TIMESTEPS and NUM_SEEDS from the
command line (the config's 1e7 x 10 seeds is hours on 2 CPU cores), JAX on the CPU, wandb
disabled (the script logs through an io_callback). Its `main` jits `make_train` and vmaps it
over the seeds; here the same function is lowered and compiled first (compile time), then run
(training time). Prints one JSON line.

    python jaxmarl_ippo_timing.py JAXMARL_CHECKOUT TOTAL_TIMESTEPS [NUM_SEEDS]
"""
import json
import os
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")
checkout, total = sys.argv[1], float(sys.argv[2])
seeds = int(sys.argv[3]) if len(sys.argv) > 3 else 1
sys.path.insert(0, os.path.join(checkout, "baselines", "IPPO"))

import jax  # noqa: E402
import wandb  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

import ippo_ff_mpe as m  # noqa: E402

config = OmegaConf.to_container(
    OmegaConf.load(os.path.join(checkout, "baselines", "IPPO", "config", "ippo_ff_mpe.yaml"))
)
config["TOTAL_TIMESTEPS"] = total
config["NUM_SEEDS"] = seeds
wandb.init(mode="disabled")
rng = jax.random.PRNGKey(config["SEED"])
rngs = jax.random.split(rng, config["NUM_SEEDS"])
train = jax.jit(jax.vmap(m.make_train(config)))
t0 = time.time()
compiled = train.lower(rngs).compile()
t1 = time.time()
out = compiled(rngs)
jax.block_until_ready(out)
t2 = time.time()
ret = out["metrics"]["returned_episode_returns"]  # [seeds, updates]: the script means each update's
per_update = ret.mean(axis=0)
frames = config["NUM_UPDATES"] * config["NUM_STEPS"] * config["NUM_ENVS"] * seeds
print(
    json.dumps(
        {
            "jax": jax.__version__,
            "devices": str(jax.devices()),
            "total_timesteps": total,
            "seeds": seeds,
            "frames": int(frames),
            "updates": int(config["NUM_UPDATES"]),
            "compile_s": round(t1 - t0, 2),
            "train_s": round(t2 - t1, 2),
            "frames_per_s_train": round(frames / (t2 - t1)),
            "frames_per_s_with_compile": round(frames / (t2 - t0)),
            "return_first_update": float(per_update[0]),
            "return_last_10_updates": float(per_update[-10:].mean()),
        }
    )
)
