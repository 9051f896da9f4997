"""Win rate and mean return of a train.csv's episodes, in bins of training frames.

    python3 results/smax/win_curve.py results/smax/mappo300k/train.csv 30000
"""
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
w = int(sys.argv[2]) if len(sys.argv) > 2 else 10000
bins = {}
for r in rows:
    b = int(r["env_steps"]) // w
    bins.setdefault(b, []).append((float(r["m_won"]), float(r["default_return"])))
for b, v in sorted(bins.items()):
    print(f"frames {b*w:>6}-{(b+1)*w:<6} episodes {len(v):4d} win rate {sum(x for x,_ in v)/len(v):.3f} mean return {sum(y for _,y in v)/len(v):.3f}")
