#!/usr/bin/env python3
"""Summarise results/maddpg/runs/*/eval.csv: per run, the mean per-agent return and agent 0's
(over the evaluation episodes); per group of seeds, the mean over seeds with a 95% t-interval.

    python3 results/maddpg/summarise.py
"""
import csv
import glob
import math
import os
import re
import statistics

T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def interval(xs):
    m = statistics.mean(xs)
    if len(xs) < 2:
        return m, float("nan")
    return m, T975.get(len(xs) - 1, 1.96) * statistics.stdev(xs) / math.sqrt(len(xs))


runs = {}
for path in sorted(glob.glob(os.path.join(os.path.dirname(__file__), "runs", "*", "eval.csv"))):
    name = os.path.basename(os.path.dirname(path))
    per_seed = {}
    focal = []
    with open(path) as f:
        for row in csv.DictReader(f):
            per_seed.setdefault(row["seed"], []).append(float(row["return"]))
            if row["agent"] == "0":
                focal.append(float(row["return"]))
    mean_agents = [statistics.mean(v) for v in per_seed.values()]
    runs[name] = (statistics.mean(mean_agents), statistics.mean(focal), len(mean_agents))

print("| run | eval episodes | mean per-agent return | agent 0's return |")
print("|---|---|---|---|")
for name, (m, f, n) in runs.items():
    print(f"| {name} | {n} | {m:.3f} | {f:.3f} |")

groups = {}
for name, v in runs.items():
    g = re.sub(r"_s\d+$", "", name)
    groups.setdefault(g, []).append(v)
print()
print("| runs (seeds) | mean per-agent return, 95% t-interval over seeds | agent 0's |")
print("|---|---|---|")
for g, vs in groups.items():
    m, h = interval([v[0] for v in vs])
    fm, fh = interval([v[1] for v in vs])
    print(f"| {g} ({len(vs)}) | {m:.3f} ± {h:.3f} | {fm:.3f} ± {fh:.3f} |")
