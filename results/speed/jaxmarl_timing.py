"""JaxMARL's own IPPO (baselines/IPPO/ippo_ff_mpe.py, its ippo_ff_mpe.yaml) or MAPPO
(baselines/MAPPO/mappo_rnn_mpe.py, its mappo_homogenous_rnn_mpe.yaml: recurrent) on
MPE_simple_spread_v3, timed: the jit compile separately from the training run.

Unchanged but for the budget and the platform: TOTAL_TIMESTEPS and NUM_SEEDS from the
command line (the configs' 1e7 x 10 or 2 seeds are hours on 2 CPU cores), JAX on the CPU, wandb
disabled; the scripts log each batch's metrics through an io_callback into `wandb.log`, which
is replaced here by a function keeping the returns. Their `main` jits `make_train` and vmaps it
over the seeds; here the same function is lowered and compiled first (compile time), then run
(training time). Prints one JSON line.

    python jaxmarl_timing.py JAXMARL_CHECKOUT ippo|mappo TOTAL_TIMESTEPS [NUM_SEEDS]
"""
import json
import os
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")
checkout, algo, total = sys.argv[1], sys.argv[2], float(sys.argv[3])
seeds = int(sys.argv[4]) if len(sys.argv) > 4 else 1
folder, module, cfg_name = {
    "ippo": ("IPPO", "ippo_ff_mpe", "ippo_ff_mpe"),
    "mappo": ("MAPPO", "mappo_rnn_mpe", "mappo_homogenous_rnn_mpe"),
}[algo]
sys.path.insert(0, os.path.join(checkout, "baselines", folder))
import importlib  # noqa: E402

import jax  # noqa: E402
import wandb  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

m = importlib.import_module(module)
config = OmegaConf.to_container(
    OmegaConf.load(os.path.join(checkout, "baselines", folder, "config", cfg_name + ".yaml"))
)
config["TOTAL_TIMESTEPS"] = total
config["NUM_SEEDS"] = seeds
wandb.init(mode="disabled")
logged = []


def keep(d):
    r = d.get("returns", d.get("returned_episode_returns"))
    logged.append(float(r))


wandb.log = keep
rng = jax.random.PRNGKey(config["SEED"])
rngs = jax.random.split(rng, config["NUM_SEEDS"])
train = jax.jit(jax.vmap(m.make_train(config)))
t0 = time.time()
compiled = train.lower(rngs).compile()
t1 = time.time()
out = compiled(rngs)
jax.block_until_ready(out)
t2 = time.time()
per_update = logged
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
            "algo": algo,
            "return_first_update": per_update[0],
            "return_last_10_updates": sum(per_update[-10:]) / len(per_update[-10:]),
        }
    )
)
