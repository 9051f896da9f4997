#!/usr/bin/env python3
"""Inference under observation noise, looked at closely (issue 13, item 5).

Runs `eftb infer` on a driving/ring checkpoint for held-out characters at several observation
noise levels, varying what the likelihood does with the data: the Gaussian std `sigma` (which
only trades the continuous fit against the discrete penalty: the argmax of the Gaussian part
alone does not depend on it), the weight of the discrete-action penalty (0: the acceleration
alone), and the trajectory length T. Writes one row per run and prints the mean accuracy per
setting and noise level.

    python3 scripts/noise_study.py --checkpoint results/driving/suite/runs/ring.train.eft.s0/checkpoint.json \
        --out results/driving/noise_study/budget_2.9pct.csv

Accuracy is the README's: 100 (1 - mean_k |c_hat_k - c_k| / c_k); L1 the sum over components.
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

# (name, extra flags): the default likelihood, then one change at a time.
SETTINGS = [
    ("default (sigma 0.4, discrete weight 1)", []),
    ("continuous only (discrete weight 0)", ["--discrete-weight", "0"]),
    ("sigma 0.1", ["--sigma", "0.1"]),
    ("sigma 1.6", ["--sigma", "1.6"]),
    ("T = 3000", ["--steps", "3000"]),
]


def run(checkpoint, character, noise, extra, seed):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "infer.csv")
        args = [
            EFTB, "infer", "--checkpoint", checkpoint, "--env", "driving/ring",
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
    k = len(character)
    est = [float(last[f"c_{i + 1}"]) for i in range(k)]
    l1 = sum(abs(e - c) for e, c in zip(est, character))
    acc = 100.0 * (1.0 - sum(abs(e - c) / c for e, c in zip(est, character)) / k)
    return est, l1, acc


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--noise", default="0,0.01,0.1", help="comma-separated noise stds")
    ap.add_argument("--characters", default=None,
                    help="JSON list of true characters (default: the 10 of suites/driving.toml)")
    ap.add_argument("--settings", default=None,
                    help="comma-separated indices into SETTINGS (default: all)")
    a = ap.parse_args()
    if not os.access(EFTB, os.X_OK):
        sys.exit(f"{EFTB} not found: run `cargo build --release` first")
    noises = [float(x) for x in a.noise.split(",")]
    characters = CHARACTERS if a.characters is None else json.loads(a.characters)
    settings = SETTINGS if a.settings is None else [SETTINGS[int(i)] for i in a.settings.split(",")]
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    rows = []
    for name, extra in settings:
        for noise in noises:
            accs = []
            errs = []
            for ci, c in enumerate(characters):
                est, l1, acc = run(a.checkpoint, c, noise, extra, seed=ci)
                accs.append(acc)
                errs.append([abs(e - t) for e, t in zip(est, c)])
                rows.append({
                    "checkpoint": a.checkpoint, "setting": name, "noise": noise,
                    "character_index": ci, "character": " ".join(map(str, c)),
                    "estimate": " ".join(f"{e:.4f}" for e in est),
                    "l1": f"{l1:.5f}", "accuracy": f"{acc:.3f}",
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
