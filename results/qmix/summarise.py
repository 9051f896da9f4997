"""Per-run figures from the eval CSVs: mean per-agent return with a 95% interval over seeds
(per-seed mean over agents first), and agent 0's. Usage: python3 results/qmix/summarise.py"""
import csv, glob, math, os, statistics as st

def ci(xs):
    m = st.mean(xs)
    h = 1.96 * st.stdev(xs) / math.sqrt(len(xs)) if len(xs) > 1 else float("nan")
    return m, h

rows = []
for f in sorted(glob.glob(os.path.join(os.path.dirname(__file__), "*", "eval.csv")) +
                glob.glob(os.path.join(os.path.dirname(__file__), "bar", "*", "eval.csv"))):
    by_seed, focal = {}, []
    for r in csv.DictReader(open(f)):
        by_seed.setdefault(r["seed"], []).append(float(r["return"]))
        if r["agent"] == "0":
            focal.append(float(r["return"]))
    per = [st.mean(v) for v in by_seed.values()]
    m, h = ci(per)
    fm, fh = ci(focal)
    rows.append((os.path.relpath(os.path.dirname(f), os.path.dirname(__file__)), len(per), m, h, fm, fh))
print("| run | eval seeds | per-agent return, 95% CI | agent 0 |")
print("|---|---|---|---|")
for r in rows:
    print(f"| {r[0]} | {r[1]} | {r[2]:.2f} ± {r[3]:.2f} | {r[4]:.2f} ± {r[5]:.2f} |")
