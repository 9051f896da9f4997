#!/usr/bin/env python3
"""Future-thinking evidence on driving/ring (issue 4, item 7c): proposed / fce / without / oracle
at n = 1..5 character groups, 10 seeds each, one EFT agent (agent 0) among 20 multi-character
policy agents. Seeds are shared across methods (same characters, same initial states), so the
summary also gives paired differences against `without`. Writes results/driving/eval/.

    python3 scripts/evidence_eval.py CHECKPOINT [SEEDS] [IMAGINATION]
"""
import csv
import math
import statistics as st
import subprocess
import sys
from pathlib import Path

ck = sys.argv[1]
seeds = int(sys.argv[2]) if len(sys.argv) > 2 else 10
imagination = sys.argv[3] if len(sys.argv) > 3 else "exact"
out = Path("results/driving/eval")
out.mkdir(parents=True, exist_ok=True)
methods = ["proposed", "fce", "without", "oracle"]
# Two-sided 95% Student-t quantiles by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
       10: 2.228, 14: 2.145, 19: 2.093, 29: 2.045}


def ci(xs):
    m = st.mean(xs)
    if len(xs) < 2:
        return m, float("inf")
    t = T95.get(len(xs) - 1, 1.96)
    return m, t * st.stdev(xs) / math.sqrt(len(xs))


focal = {}
for n in range(1, 6):
    for m in methods:
        path = out / f"{m}_n{n}_{imagination}.csv"
        subprocess.run(
            ["target/release/eftb", "eval", "--checkpoint", ck, "--env", "driving/ring", "--method", m,
             "--groups", str(n), "--seeds", str(seeds), "--imagination", imagination, "--out", str(path)],
            check=True, stdout=subprocess.DEVNULL)
        rows = list(csv.DictReader(open(path)))
        focal[(m, n)] = [float(r["return"]) for r in rows if r["agent"] == "0"]

lines = ["n,method,mean_return,ci95_half_width,paired_diff_vs_without,paired_ci95_half_width"]
print(f"D {imagination}, {seeds} seeds; return of agent 0 (mean ± 95% CI) and paired difference to without")
for n in range(1, 6):
    base = focal[("without", n)]
    cells = []
    for m in methods:
        mean, hw = ci(focal[(m, n)])
        d, dhw = ci([a - b for a, b in zip(focal[(m, n)], base)])
        lines.append(f"{n},{m},{mean:.3f},{hw:.3f},{d:.3f},{dhw:.3f}")
        cells.append(f"{m} {mean:.1f}±{hw:.1f} (Δ {d:+.2f}±{dhw:.2f})")
    print(f"n={n}: " + " | ".join(cells))
(out / f"summary_{imagination}.csv").write_text("\n".join(lines) + "\n")
