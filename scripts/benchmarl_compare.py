#!/usr/bin/env python3
"""BenchMARL 1.5.2 on MPE simple_spread (PettingZoo 1.24.3), the peer the Rust learners are measured against.

Runs BenchMARL's own ``Experiment`` (no re-implementation) for one algorithm, CPU only, one torch
thread, and writes a JSON with the training frames per second and the final deterministic
evaluation return per agent. Setup: ``scripts/setup-benchmarl.sh`` (venv at /work/benchmarl-venv).

    /work/benchmarl-venv/bin/python scripts/benchmarl_compare.py --algo mappo --frames 60000 --seed 0 \
        --out results/benchmarl/mappo_f60000_s0.json

Task: PettingZoo ``simple_spread_v3``, N = 3, ``max_cycles`` = 25 (BenchMARL's yaml says 100; we set
25, the episode length BASELINES.md uses), ``local_ratio`` 0.5 (BenchMARL's and PettingZoo's default).
Continuous actions for maddpg/iddpg/mappo/ippo (BenchMARL's ``prefer_continuous_actions: True``),
discrete (5 actions) for qmix/vdn/iql, which BenchMARL only runs discrete; ``--discrete`` forces the
discrete mode for the others too.

What is timed: ``Experiment.run()`` only (collection + training of every iteration; BenchMARL's
in-loop evaluation is switched off with ``evaluation=False``, loggers are off, no checkpoints), so
frames/s = frames collected / wall seconds of training; the process CPU seconds of the same loop
are reported too (frames_per_cpu_s), a figure less sensitive to other load on a shared machine. Setup (env + network construction) and
the final evaluation are timed separately and reported but not included.

Return: BenchMARL's ``Logger.log_evaluation`` reports, per episode, ``reward.sum(time).mean(agents)``
of the group's per-agent rewards (``("next", "agent", "reward")``, shape [T, n_agents, 1]), i.e.
already the per-agent episode return averaged over agents, NOT a team sum. PettingZoo's
simple_spread gives each agent ``(1 - local_ratio) * global + local_ratio * own_collisions``. We take
the rollouts of BenchMARL's own ``_evaluation_loop`` (deterministic actions, ``--eval-episodes``
episodes of 25 steps, via the ``on_evaluation_end`` callback) and compute that same figure, plus each
agent's own mean return (agent 0 is the focal agent) and the standard error. A frame is one
environment step of all agents (BenchMARL's ``batch.numel()``).

Hyperparameter flags (default: BenchMARL 1.5.2's yaml; None = keep it) and the config key each sets:
  ExperimentConfig (benchmarl/conf/experiment/base_experiment.yaml)
    --lr                      lr                                   (5e-5)
    --adam-eps                adam_eps                             (1e-6)
    --gamma                   gamma                                (0.99)
    --clip-grad-val           clip_grad_val                        (5; 'none' = no clipping)
    --clip-grad-norm          clip_grad_norm                       (true: norm, false: value)
    --polyak-tau              polyak_tau (soft_target_update=true) (0.005)
    --hard-target-update N    soft_target_update=false, hard_target_update_frequency=N (opt. steps)
    --eps-init / --eps-end    exploration_eps_init / exploration_eps_end (0.8 / 0.01; epsilon of
                              qmix/vdn/iql's EGreedy, sigma of maddpg/iddpg's AdditiveGaussian)
    --eps-anneal-frames       exploration_anneal_frames            (None = frames / 3)
    --frames-per-batch        on_policy_collected_frames_per_batch or off_policy_collected_frames_per_batch (6000)
    --n-envs                  on_policy_n_envs_per_worker or off_policy_n_envs_per_worker (10)
    --minibatch-iters         on_policy_n_minibatch_iters          (45)
    --minibatch-size          on_policy_minibatch_size             (400)
    --optimizer-steps         off_policy_n_optimizer_steps         (1000 per collected batch)
    --batch-size              off_policy_train_batch_size          (128)
    --buffer-size             off_policy_memory_size               (1,000,000 frames)
    --init-random-frames      off_policy_init_random_frames        (0)
    --share-policy-params     share_policy_params                  (true)
  AlgorithmConfig (benchmarl/conf/algorithm/<algo>.yaml)
    --share-param-critic      share_param_critic (maddpg, iddpg, mappo, ippo) (true)
    --clip-epsilon            clip_epsilon (mappo, ippo)           (0.2)
    --entropy-coef            entropy_coef (mappo, ippo)           (0.0)
    --critic-coef             critic_coef (mappo, ippo)            (1.0)
    --lmbda                   lmbda, GAE lambda (mappo, ippo)      (0.9)
    --mixing-embed-dim        mixing_embed_dim (qmix)              (32)
    --loss-function           loss_function (maddpg, iddpg, qmix, vdn, iql) / loss_critic_type (mappo, ippo) (l2)
    --alg KEY=VALUE           any other algorithm key (value parsed as YAML/JSON scalar)
  MlpConfig (benchmarl/conf/model/layers/mlp.yaml), actor and critic alike
    --hidden 256,256          num_cells                            ([256, 256])
    --activation Tanh         activation_class = torch.nn.<name>   (Tanh)
    --exp KEY=VALUE           any other experiment key
There is no agent-id input in BenchMARL's MLP: with ``share_policy_params`` the agents of the group
share one network over their own observations (simple_spread's observations are agent-centred).

Running the Rust side at the same budget: see results/benchmarl/README.md.
"""
from __future__ import annotations

import os

# One thread from the start: torch reads these when its thread pools are created (torchrl's batched
# envs reset torch.set_num_threads on close, so the count is also re-set and recorded below).
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import dataclasses
import json
import math
import platform
import sys
import tempfile
import time

ALGOS = ("maddpg", "mappo", "qmix", "iddpg", "ippo", "vdn", "iql")
DISCRETE_ONLY = ("qmix", "vdn", "iql")


def _scalar(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _kv(text: str):
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    return k.strip(), _scalar(v.strip())


def _bool(text: str) -> bool:
    v = _scalar(text)
    if not isinstance(v, bool):
        raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")
    return v


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", required=True, choices=ALGOS)
    p.add_argument("--frames", type=int, required=True, help="experiment.max_n_frames")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=100, help="experiment.evaluation_episodes")
    p.add_argument("--out", default=None, help="JSON path (also printed on stdout)")
    p.add_argument("--discrete", action="store_true", help="prefer_continuous_actions=false")
    p.add_argument("--max-cycles", type=int, default=25, help="task max_cycles (episode length)")
    p.add_argument("--n-agents", type=int, default=3, help="task N")
    p.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    p.add_argument("--dry-run", action="store_true",
                   help="build the experiment, print the hyperparameters it would use, do not train")
    g = p.add_argument_group("experiment")
    g.add_argument("--lr", type=float)
    g.add_argument("--adam-eps", type=float)
    g.add_argument("--gamma", type=float)
    g.add_argument("--clip-grad-val", help="a number, or 'none' for no clipping")
    g.add_argument("--clip-grad-norm", type=_bool)
    g.add_argument("--polyak-tau", type=float)
    g.add_argument("--hard-target-update", type=int)
    g.add_argument("--eps-init", type=float)
    g.add_argument("--eps-end", type=float)
    g.add_argument("--eps-anneal-frames", type=int)
    g.add_argument("--frames-per-batch", type=int)
    g.add_argument("--n-envs", type=int)
    g.add_argument("--minibatch-iters", type=int)
    g.add_argument("--minibatch-size", type=int)
    g.add_argument("--optimizer-steps", type=int)
    g.add_argument("--batch-size", type=int)
    g.add_argument("--buffer-size", type=int)
    g.add_argument("--init-random-frames", type=int)
    g.add_argument("--share-policy-params", type=_bool)
    g.add_argument("--exp", type=_kv, action="append", default=[], metavar="KEY=VALUE")
    a = p.add_argument_group("algorithm")
    a.add_argument("--share-param-critic", type=_bool)
    a.add_argument("--clip-epsilon", type=float)
    a.add_argument("--entropy-coef", type=float)
    a.add_argument("--critic-coef", type=float)
    a.add_argument("--lmbda", type=float)
    a.add_argument("--mixing-embed-dim", type=int)
    a.add_argument("--loss-function")
    a.add_argument("--alg", type=_kv, action="append", default=[], metavar="KEY=VALUE")
    m = p.add_argument_group("model")
    m.add_argument("--hidden", help="comma-separated layer widths, e.g. 64,64")
    m.add_argument("--activation", help="torch.nn class name, e.g. ReLU, Tanh")
    m.add_argument("--model", choices=("mlp", "gru"), default="mlp",
                   help="mlp: BenchMARL's MlpConfig (--hidden widths); gru: SequenceModelConfig of "
                        "an MlpConfig (--hidden widths but the last, which is the GRU's input) and a "
                        "GruConfig (--gru-hidden units, then one linear layer to the output): "
                        "EFT-Bench's agent = \"rnn\" (fc 64 x 2 -> GRU 64 -> output)")
    m.add_argument("--gru-hidden", type=int, default=64)
    return p.parse_args(argv)


def _set(cfg, key, value, what):
    if value is None:
        return
    if not hasattr(cfg, key):
        raise SystemExit(f"benchmarl_compare: {what} has no key {key!r}")
    setattr(cfg, key, value)


def _plain(value):
    """JSON-able view of a config value (classes by dotted name)."""
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return repr(value)


def _cfg_dict(cfg):
    return {f.name: _plain(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}


def _mean_se(xs):
    n = len(xs)
    mean = sum(xs) / n
    if n < 2:
        return mean, float("nan")
    var = sum((x - mean) ** 2 for x in xs) / (n - 1)
    return mean, math.sqrt(var / n)


import torch  # noqa: E402
from benchmarl.experiment.callback import Callback  # noqa: E402  (module level: BenchMARL pickles callbacks)


class Record(Callback):
    """Records each collected batch (frames, time, BenchMARL's collection return) and keeps the
    rollouts of the final evaluation."""

    def __init__(self):
        super().__init__()
        self.rollouts = None
        self.iters = []
        self.t0 = None

    def on_batch_collected(self, batch):
        e = self.experiment
        self.iters.append({
            "iter": e.n_iters_performed,
            "frames": e.total_frames,
            "elapsed_s": round(time.perf_counter() - self.t0, 3) if self.t0 else None,
            "collection_mean_return_per_agent": e.mean_return,
            "torch_num_threads": torch.get_num_threads(),
        })

    def on_evaluation_end(self, rollouts):
        self.rollouts = rollouts


def main(argv=None):
    args = parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(1)

    import benchmarl
    from benchmarl.algorithms import algorithm_config_registry
    from benchmarl.environments import PettingZooTask
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    on_policy = args.algo in ("mappo", "ippo")

    # --- experiment config: BenchMARL's yaml, then our overrides -------------------------------
    exp = ExperimentConfig.get_from_yaml()
    exp.sampling_device = exp.train_device = exp.buffer_device = "cpu"
    exp.max_n_frames = args.frames
    exp.max_n_iters = None
    exp.evaluation = False  # no in-loop evaluation: the timed loop is training only
    exp.evaluation_episodes = args.eval_episodes
    exp.evaluation_deterministic_actions = True
    exp.render = False
    exp.loggers = []
    exp.create_json = False
    exp.checkpoint_interval = 0
    exp.checkpoint_at_end = False
    exp.prefer_continuous_actions = not args.discrete
    pre = "on_policy_" if on_policy else "off_policy_"
    _set(exp, "lr", args.lr, "experiment")
    _set(exp, "adam_eps", args.adam_eps, "experiment")
    _set(exp, "gamma", args.gamma, "experiment")
    if args.clip_grad_val is not None:
        exp.clip_grad_val = None if args.clip_grad_val.lower() in ("none", "null") else float(args.clip_grad_val)
    _set(exp, "clip_grad_norm", args.clip_grad_norm, "experiment")
    if args.polyak_tau is not None:
        exp.soft_target_update = True
        exp.polyak_tau = args.polyak_tau
    if args.hard_target_update is not None:
        exp.soft_target_update = False
        exp.hard_target_update_frequency = args.hard_target_update
    _set(exp, "exploration_eps_init", args.eps_init, "experiment")
    _set(exp, "exploration_eps_end", args.eps_end, "experiment")
    _set(exp, "exploration_anneal_frames", args.eps_anneal_frames, "experiment")
    _set(exp, pre + "collected_frames_per_batch", args.frames_per_batch, "experiment")
    _set(exp, pre + "n_envs_per_worker", args.n_envs, "experiment")
    for flag, key in (("minibatch_iters", "on_policy_n_minibatch_iters"),
                      ("minibatch_size", "on_policy_minibatch_size"),
                      ("optimizer_steps", "off_policy_n_optimizer_steps"),
                      ("batch_size", "off_policy_train_batch_size"),
                      ("buffer_size", "off_policy_memory_size"),
                      ("init_random_frames", "off_policy_init_random_frames")):
        value = getattr(args, flag)
        if value is not None and key.startswith("on_") != on_policy:
            raise SystemExit(f"benchmarl_compare: --{flag.replace('_', '-')} ({key}) does not apply to {args.algo}")
        _set(exp, key, value, "experiment")
    _set(exp, "share_policy_params", args.share_policy_params, "experiment")
    for k, v in args.exp:
        _set(exp, k, v, "experiment")
    workdir = tempfile.mkdtemp(prefix=f"benchmarl_{args.algo}_")
    exp.save_folder = workdir

    # --- algorithm config ----------------------------------------------------------------------
    alg = algorithm_config_registry[args.algo].get_from_yaml()
    _set(alg, "share_param_critic", args.share_param_critic, args.algo)
    _set(alg, "clip_epsilon", args.clip_epsilon, args.algo)
    _set(alg, "entropy_coef", args.entropy_coef, args.algo)
    _set(alg, "critic_coef", args.critic_coef, args.algo)
    _set(alg, "lmbda", args.lmbda, args.algo)
    _set(alg, "mixing_embed_dim", args.mixing_embed_dim, args.algo)
    if args.loss_function is not None:
        _set(alg, "loss_critic_type" if on_policy else "loss_function", args.loss_function, args.algo)
    for k, v in args.alg:
        _set(alg, k, v, args.algo)

    # --- models (actor and critic: BenchMARL's default MLP, or an MLP then a GRU) --------------
    model = MlpConfig.get_from_yaml()
    critic = MlpConfig.get_from_yaml()
    for cfg in (model, critic):
        if args.hidden:
            cfg.num_cells = [int(x) for x in args.hidden.split(",")]
        if args.activation:
            cls = getattr(torch.nn, args.activation, None)
            if not isinstance(cls, type):
                raise SystemExit(f"benchmarl_compare: torch.nn has no {args.activation!r}")
            cfg.activation_class = cls
    if args.model == "gru":
        from benchmarl.models import GruConfig, SequenceModelConfig

        def recurrent(mlp):
            # The MLP's last width becomes its output (the GRU's input), as EFT-Bench's fc 64 x 2.
            cells = list(mlp.num_cells)
            if not cells:
                raise SystemExit("benchmarl_compare: --model gru needs --hidden with a width")
            first = MlpConfig(num_cells=cells[:-1], layer_class=mlp.layer_class,
                              activation_class=mlp.activation_class)
            gru = GruConfig.get_from_yaml()
            gru.hidden_size = args.gru_hidden
            gru.mlp_num_cells = []
            return SequenceModelConfig(model_configs=[first, gru], intermediate_sizes=[cells[-1]])

        model, critic = recurrent(model), recurrent(critic)

    # --- task ----------------------------------------------------------------------------------
    task = PettingZooTask.SIMPLE_SPREAD.get_from_yaml()
    task.config["max_cycles"] = args.max_cycles
    task.config["N"] = args.n_agents

    rec = Record()
    t_setup = time.perf_counter()
    experiment = Experiment(task=task, algorithm_config=alg, model_config=model,
                            critic_model_config=critic, seed=args.seed, config=exp,
                            callbacks=[rec])
    setup_s = time.perf_counter() - t_setup

    torch.set_num_threads(args.threads)
    if args.dry_run:
        experiment.close()
        return {"algo": args.algo, "dry_run": True, "continuous_actions": experiment.continuous_actions,
                "hyperparameters": {"experiment": _cfg_dict(exp), "algorithm": _cfg_dict(alg),
                                    "model": _cfg_dict(model), "critic_model": _cfg_dict(critic),
                                    "task": _plain(dict(task.config))}}
    # Experiment.run() closes the envs at its end; keep them open for the final evaluation.
    real_close = experiment.close
    experiment.close = lambda: None
    cpu0 = time.process_time()
    rec.t0 = time.perf_counter()
    experiment.run()
    train_s = time.perf_counter() - rec.t0
    train_cpu_s = time.process_time() - cpu0

    t_eval = time.perf_counter()
    experiment._evaluation_loop()  # BenchMARL's own evaluation: deterministic, eval_episodes episodes
    eval_s = time.perf_counter() - t_eval
    real_close()

    # --- per-agent return from BenchMARL's evaluation rollouts ---------------------------------
    ep_means, per_agent, lengths = [], None, []
    for td in rec.rollouts:
        done = experiment.logger._get_global_done(td).squeeze(-1)
        idx = done.nonzero(as_tuple=True)[0]
        if idx.numel() > 0:
            td = td[: idx[0] + 1]
        lengths.append(td.batch_size[0])
        group_returns = []
        for group in experiment.group_map:
            r = experiment.logger._get_reward(group, td, remove_agent_dim=False)  # [T, n_agents, 1]
            agent_ret = r.sum(0).squeeze(-1)  # [n_agents]
            group_returns.append(agent_ret)
        agent_ret = torch.cat(group_returns)
        per_agent = [[] for _ in agent_ret] if per_agent is None else per_agent
        for i, v in enumerate(agent_ret.tolist()):
            per_agent[i].append(v)
        ep_means.append(agent_ret.mean().item())
    mean, se = _mean_se(ep_means)

    import importlib.metadata as md
    versions = {n: md.version(n) for n in ("benchmarl", "torch", "torchrl", "tensordict", "pettingzoo", "numpy", "gymnasium")}
    result = {
        "algo": args.algo,
        "env": "pettingzoo/simple_spread_v3",
        "seed": args.seed,
        "frames": experiment.total_frames,
        "frames_requested": args.frames,
        "iterations": experiment.n_iters_performed,
        "train_wall_s": round(train_s, 3),
        "frames_per_s": round(experiment.total_frames / train_s, 2),
        "train_cpu_s": round(train_cpu_s, 3),
        "frames_per_cpu_s": round(experiment.total_frames / train_cpu_s, 2),
        "benchmarl_total_time_s": round(experiment.total_time, 3),
        "setup_s": round(setup_s, 3),
        "eval_wall_s": round(eval_s, 3),
        "continuous_actions": experiment.continuous_actions,
        "eval": {
            "episodes": len(ep_means),
            "deterministic": True,
            "episode_length": sorted(set(lengths)),
            "return_per_agent_mean": mean,
            "return_per_agent_se": se,
            "return_per_agent_ci95": [mean - 1.96 * se, mean + 1.96 * se],
            "agent_returns_mean": [sum(a) / len(a) for a in per_agent],
            "focal_agent0_return_mean": sum(per_agent[0]) / len(per_agent[0]),
            "definition": "per episode: sum over the episode's steps of each agent's own reward, mean over agents (= BenchMARL eval/reward/episode_reward); then mean over episodes",
        },
        "training_curve": rec.iters,
        "hyperparameters": {
            "experiment": _cfg_dict(exp),
            "algorithm": _cfg_dict(alg),
            "model": _cfg_dict(model),
            "critic_model": _cfg_dict(critic),
            "task": _plain(dict(task.config)),
            "torch_num_threads": sorted({it["torch_num_threads"] for it in rec.iters}),
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
        },
        "versions": versions,
        "python": sys.version.split()[0],
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "loadavg_start_end": None},
        "command": " ".join([os.path.basename(sys.executable)] + sys.argv),
    }
    return result


if __name__ == "__main__":
    load0 = os.getloadavg()
    res = main()
    if res.get("dry_run"):
        print(json.dumps(res, indent=1))
        sys.exit(0)
    res["machine"]["loadavg_start_end"] = [list(load0), list(os.getloadavg())]
    text = json.dumps(res, indent=1)
    args = parse_args()
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text + "\n")
    summary = {k: res[k] for k in ("algo", "frames", "frames_per_s", "train_wall_s")}
    summary["return_per_agent"] = res["eval"]["return_per_agent_mean"]
    print(text)
    print("SUMMARY " + json.dumps(summary), file=sys.stderr)
