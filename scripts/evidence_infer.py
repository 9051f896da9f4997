#!/usr/bin/env python3
"""Inference evidence on driving/ring (issue 4, item 7b): held-out characters, T = 1000,
L = 500, at observation noise 0 / 0.01 / 0.05 / 0.1 / 0.2 / 0.3; plus iterations to reach
L1 <= 5e-4 against T (the paper's Fig. 3). Writes results/driving/infer/*.csv and prints a table.

    python3 scripts/evidence_infer.py CHECKPOINT [N_CHARACTERS]
"""
import csv
import random
import subprocess
import sys
from pathlib import Path

ck = sys.argv[1]
n_chars = int(sys.argv[2]) if len(sys.argv) > 2 else 10
out = Path("results/driving/infer")
out.mkdir(parents=True, exist_ok=True)
rng = random.Random(2024)
# Held out: drawn afresh (not the training draws) inside the training box.
lo, hi = [1.5, 0.1, 0.1], [2.0, 0.5, 0.5]
chars = [[round(rng.uniform(l, h), 3) for l, h in zip(lo, hi)] for _ in range(n_chars)]


def run(c, steps, iters, noise, seed, path):
    subprocess.run(
        ["target/release/eftb", "infer", "--checkpoint", ck, "--env", "driving/ring",
         "--character", ",".join(map(str, c)), "--steps", str(steps), "--iterations", str(iters),
         "--noise", str(noise), "--seed", str(seed), "--out", str(path)],
        check=True, stdout=subprocess.DEVNULL)
    rows = list(csv.DictReader(open(path)))
    return rows


summary = []
for noise in [0.0, 0.01, 0.05, 0.1, 0.2, 0.3]:
    for i, c in enumerate(chars):
        path = out / f"trace_T1000_noise{noise}_char{i}.csv"
        rows = run(c, 1000, 500, noise, 100 + i, path)
        if noise != 0.0:
            path.unlink()  # keep only the noise-free traces (the others are summarised)
        last = rows[-1]
        c_hat = [float(last[f"c_{k + 1}"]) for k in range(3)]
        first = next((int(r["iteration"]) for r in rows if float(r["l1"]) < 0.05), None)
        acc = 100 * (1 - sum(abs(a - b) / b for a, b in zip(c_hat, c)) / 3)
        summary.append(dict(noise=noise, char=i, c_1=c[0], c_2=c[1], c_3=c[2],
                            c_hat_1=c_hat[0], c_hat_2=c_hat[1], c_hat_3=c_hat[2],
                            l1=float(last["l1"]), first_iter_l1_below_0_05=first if first else "",
                            accuracy_pct=round(acc, 3)))
with open(out / "summary_T1000_L500.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(summary[0].keys()))
    w.writeheader()
    w.writerows(summary)

print("noise  mean_L1   max_L1   reached_L1<0.05  mean_first_iter  accuracy%")
for noise in sorted({s["noise"] for s in summary}):
    ss = [s for s in summary if s["noise"] == noise]
    reached = [s for s in ss if s["first_iter_l1_below_0_05"] != ""]
    mi = sum(s["first_iter_l1_below_0_05"] for s in reached) / len(reached) if reached else float("nan")
    print(f"{noise:<6} {sum(s['l1'] for s in ss) / len(ss):.5f}  {max(s['l1'] for s in ss):.5f}  "
          f"{len(reached)}/{len(ss)}            {mi:7.1f}          {sum(s['accuracy_pct'] for s in ss) / len(ss):.2f}")

# Fig. 3: iterations to L1 <= 5e-4 against T (noise-free, up to 2000 iterations).
fig3 = []
for steps in [100, 250, 500, 1000, 2000]:
    for i, c in enumerate(chars[:5]):
        path = out / "tmp.csv"
        rows = run(c, steps, 2000, 0.0, 300 + i, path)
        it = next((int(r["iteration"]) for r in rows if float(r["l1"]) <= 5e-4), None)
        fig3.append(dict(T=steps, char=i, iterations_to_l1_5e_4=it if it else "", final_l1=float(rows[-1]["l1"])))
(out / "tmp.csv").unlink()
with open(out / "fig3_iterations_vs_T.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(fig3[0].keys()))
    w.writeheader()
    w.writerows(fig3)
print("T     reached  mean_iterations_to_L1<=5e-4")
for steps in sorted({r["T"] for r in fig3}):
    rs = [r for r in fig3 if r["T"] == steps and r["iterations_to_l1_5e_4"] != ""]
    mean = sum(r["iterations_to_l1_5e_4"] for r in rs) / len(rs) if rs else float("nan")
    print(f"{steps:<5} {len(rs)}/5      {mean:.1f}")
