#!/usr/bin/env python3
"""Inference under observation noise, looked at closely (issue 13, item 5).

Runs `eftb infer` on a checkpoint (in its own environment, or `--env`) for held-out characters
at several observation noise levels, varying what the likelihood does with the data: the
Gaussian std `sigma` (which only trades the continuous fit against the discrete penalty: the
argmax of the Gaussian part alone does not depend on it), the weight of the discrete-action
penalty (0: the acceleration alone), the trajectory length T, and the errors-in-variables
likelihood (issue 23, item 6; `results/eiv/`). Writes one row per run and prints the mean
accuracy per setting and noise level.

    python3 scripts/noise_study.py --checkpoint results/driving/suite/runs/ring.train.eft.s0/checkpoint.json \
        --out results/driving/noise_study/budget_2.9pct.csv

Accuracy is the README's: 100 (1 - mean_k |c_hat_k - c_k| / c_k), the mean over the components
whose true value is not 0 (all of them on driving/ring; on driving/ring-eftm, whose character is
[c1 1{v*=3.5}, c1 1{v*=4.0}, c2, c3], the three of the true v*'s box: an estimate in the other
v*'s box scores 0 on c1). L1 is the sum over all components.
Needs `cargo build --release` (it runs target/release/eftb). Standard library only.
"""

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EFTB = os.path.join(ROOT, "target", "release", "eftb")

# The held-out characters of suites/driving.toml (drawn once from the training box).
CHARACTERS = [
    [1.560, 0.301, 0.305], [1.930, 0.141, 0.189], [1.801, 0.323, 0.413], [1.774, 0.392, 0.407],
    [1.876, 0.335, 0.196], [1.807, 0.144, 0.427], [1.725, 0.426, 0.374], [1.840, 0.184, 0.201],
    [1.990, 0.472, 0.422], [2.000, 0.305, 0.131],
]

# driving/ring-eftm (issue 23): the same 10 (c1, c2, c3), v* alternating 3.5, 4.0 (the authors'
# two training values), c1 in the slot of its v*.
CHARACTERS_EFTM = [
    [c[0], 0.0, c[1], c[2]] if i % 2 == 0 else [0.0, c[0], c[1], c[2]]
    for i, c in enumerate(CHARACTERS)
]

# (name, extra flags): the default likelihood, then one change at a time.
SETTINGS = [
    ("default (sigma 0.4, discrete weight 1)", []),
    ("continuous only (discrete weight 0)", ["--discrete-weight", "0"]),
    ("sigma 0.1", ["--sigma", "0.1"]),
    ("sigma 1.6", ["--sigma", "1.6"]),
    ("T = 3000", ["--steps", "3000"]),
    # Issue 23 item 6: the errors-in-variables likelihood (variance sigma^2 + s^2 |d mu / d o|^2,
    # s the run's --noise), otherwise the default's settings.
    ("eiv (errors in variables, sigma 0.4, discrete weight 1)", ["--likelihood", "eiv"]),
]


def run(checkpoint, env, character, noise, extra, seed):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "infer.csv")
        args = [
            EFTB, "infer", "--checkpoint", checkpoint, "--env", env,
            "--character", ",".join(str(c) for c in character), "--iterations", "500",
            "--noise", str(noise), "--seed", str(seed), "--out", out,
        ]
        if "--steps" not in extra:
            args += ["--steps", "1000"]
        args += extra
        subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
        with open(out) as f:
            rows = list(csv.DictReader(f))
    last = rows[-1]
    est = [float(last[f"c_{i + 1}"]) for i in range(len(character))]
    return est, l1(est, character), accuracy(est, character)


def l1(est, character):
    return sum(abs(e - c) for e, c in zip(est, character))


def accuracy(est, character):
    """100 (1 - mean |c_hat_k - c_k| / c_k) over the components k with c_k != 0."""
    terms = [abs(e - c) / abs(c) for e, c in zip(est, character) if c != 0.0]
    if not terms:
        sys.exit(f"character {character}: every component is 0, the accuracy is undefined")
    return 100.0 * (1.0 - sum(terms) / len(terms))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--env", default=None,
                    help="environment id (default: the checkpoint's own, e.g. driving/ring)")
    ap.add_argument("--noise", default="0,0.01,0.1", help="comma-separated noise stds")
    ap.add_argument("--characters", default=None,
                    help="JSON list of true characters (default: the 10 of suites/driving.toml; on "
                         "driving/ring-eftm the same with v* alternating 3.5, 4.0)")
    ap.add_argument("--settings", default=None,
                    help="comma-separated indices into SETTINGS (default: all)")
    a = ap.parse_args()
    if not os.access(EFTB, os.X_OK):
        sys.exit(f"{EFTB} not found: run `cargo build --release` first")
    env = a.env
    if env is None:
        with open(a.checkpoint) as f:
            env = json.load(f)["env"]["id"]
    noises = [float(x) for x in a.noise.split(",")]
    if a.characters is not None:
        characters = json.loads(a.characters)
    elif env == "driving/ring-eftm":
        characters = CHARACTERS_EFTM
    else:
        characters = CHARACTERS
    settings = SETTINGS if a.settings is None else [SETTINGS[int(i)] for i in a.settings.split(",")]
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    rows = []
    for name, extra in settings:
        for noise in noises:
            accs = []
            errs = []
            for ci, c in enumerate(characters):
                est, dist, acc = run(a.checkpoint, env, c, noise, extra, seed=ci)
                accs.append(acc)
                errs.append([abs(e - t) for e, t in zip(est, c)])
                rows.append({
                    "checkpoint": a.checkpoint, "env": env, "setting": name, "noise": noise,
                    "character_index": ci, "character": " ".join(map(str, c)),
                    "estimate": " ".join(f"{e:.4f}" for e in est),
                    "l1": f"{dist:.5f}", "accuracy": f"{acc:.3f}",
                })
            sd = statistics.stdev(accs) if len(accs) > 1 else 0.0
            per = " ".join(f"c{k + 1} {statistics.mean(e[k] for e in errs):.3f}"
                           for k in range(len(errs[0])))
            print(f"{name:42s} noise {noise:<5} accuracy {statistics.mean(accs):6.1f} ± {sd:4.1f} % "
                  f"(n = {len(accs)}); mean |error| {per}", flush=True)
    with open(a.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
