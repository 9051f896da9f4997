#!/usr/bin/env python3
"""The tables of results/eiv/README.md from CSVs of scripts/noise_study.py (issue 23, item 6).

    python3 results/eiv/summarise.py results/eiv/ring_seed0.csv [more.csv ...]

Accuracy is the driving README's: 100 (1 - mean_k |c_hat_k - c_k| / c_k) per character, the mean
over the components whose true value is not 0 (as scripts/noise_study.py writes it; on
driving/ring-eftm that leaves the three of the true v*'s box). Each table gives its mean over the
characters with a 95 % t interval, per noise level, for the default likelihood and `eiv`; the
paired difference eiv - default (the same trajectories: the study seeds each character's run by
its index); the mean L1 of each; and beside them (in accuracy and in L1) the two chance baselines with the same
definition on the same characters:

* box centre: always answering the centre of one box of the checkpoint's `character_space` (for
  a union of boxes, the box whose centre scores best on these characters: the stronger
  baseline);
* uniform: a uniform random guess in the space, its expectation, exact: E|U - c| =
  ((c - lo)^2 + (hi - c)^2) / (2 (hi - lo)) for U uniform on [lo, hi] and c inside it
  (|(lo + hi) / 2 - c| outside it, or where lo = hi);
  for a union, each box with probability 1 / (number of boxes) (the authors draw v* uniformly
  from its two values).

For a union, a last column counts the estimates that lie in the box holding the true character
(on driving/ring-eftm: the right v*). Standard library only.
"""

import csv
import json
import math
import statistics
import sys

# Two-sided 95 % t quantiles by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
       9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 19: 2.093}


def ci(xs):
    m = statistics.mean(xs)
    if len(xs) < 2:
        return m, float("nan")
    return m, T95.get(len(xs) - 1, 1.96) * statistics.stdev(xs) / math.sqrt(len(xs))


def accuracy_of(errors, c):
    """100 (1 - mean_k errors_k / c_k) over the components with c_k != 0."""
    terms = [e / abs(t) for e, t in zip(errors, c) if t != 0.0]
    return 100.0 * (1.0 - sum(terms) / len(terms))


def accuracy(est, c):
    return accuracy_of([abs(e - t) for e, t in zip(est, c)], c)


def uniform_error(t, lo, hi):
    """E|U - t| for U uniform on [lo, hi]."""
    if t <= lo or t >= hi:
        return abs((lo + hi) / 2 - t)
    return ((t - lo) ** 2 + (hi - t) ** 2) / (2 * (hi - lo))


def uniform_errors(c, lo, hi):
    return [uniform_error(t, l, h) for t, l, h in zip(c, lo, hi)]


def boxes_of(space, path):
    kind = space.get("kind")
    if kind == "box":
        return [(space["low"], space["high"])]
    if kind == "union":
        return [(b["low"], b["high"]) for b in space["boxes"]]
    sys.exit(f"{path}: character_space is a `{kind}`; the chance baselines here need a box or "
             "a union of boxes")


def inside(c, box, tol=1e-4):
    lo, hi = box
    return all(l - tol <= v <= h + tol for v, l, h in zip(c, lo, hi))


def fmt(xs):
    if not xs:
        return "–"
    m, h = ci(xs)
    return f"{m:.1f} ± {h:.1f}"


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for path in sys.argv[1:]:
        rows = list(csv.DictReader(open(path)))
        if not rows:
            sys.exit(f"{path}: no rows")
        ckpt = rows[0]["checkpoint"]
        boxes = boxes_of(json.load(open(ckpt))["character_space"], ckpt)
        chars, acc, dist, right = {}, {}, {}, {}
        for r in rows:
            i = int(r["character_index"])
            chars[i] = [float(v) for v in r["character"].split()]
            if all(v == 0.0 for v in chars[i]):
                sys.exit(f"{path}: character {chars[i]} is all 0: the accuracy is undefined")
            kind = "eiv" if r["setting"].startswith("eiv") else "default"
            key = (float(r["noise"]), kind)
            est = [float(v) for v in r["estimate"].split()]
            acc.setdefault(key, {})[i] = float(r["accuracy"])
            dist.setdefault(key, {})[i] = float(r["l1"])
            home = [b for b in boxes if inside(chars[i], b)]
            right.setdefault(key, {})[i] = bool(home) and inside(est, home[0])
        cs = [chars[i] for i in sorted(chars)]
        centres = [[(a + b) / 2 for a, b in zip(lo, hi)] for lo, hi in boxes]
        best = max(centres, key=lambda ce: statistics.mean(accuracy(ce, c) for c in cs))
        box = [accuracy(best, c) for c in cs]
        unif = [statistics.mean(accuracy_of(uniform_errors(c, lo, hi), c) for lo, hi in boxes)
                for c in cs]
        box_l1 = statistics.mean(sum(abs(e - t) for e, t in zip(best, c)) for c in cs)
        unif_l1 = statistics.mean(statistics.mean(sum(uniform_errors(c, lo, hi))
                                                  for lo, hi in boxes) for c in cs)
        union = len(boxes) > 1
        env = rows[0].get("env", "driving/ring")
        print(f"## {path} ({env}, {len(cs)} characters; {ckpt})\n")
        head = ["noise std", "default %", "eiv %", "eiv − default (paired)", "L1 default",
                "L1 eiv", "chance: box centre %", "chance: uniform %",
                "chance L1: centre / uniform"]
        if union:
            head.append("in the true box: default / eiv")
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for noise in sorted({n for n, _ in acc}):
            d, e = acc.get((noise, "default"), {}), acc.get((noise, "eiv"), {})
            both = sorted(set(d) & set(e))
            diff = ci([e[i] - d[i] for i in both]) if both else None
            ld, le = dist.get((noise, "default"), {}), dist.get((noise, "eiv"), {})
            cells = [fmt(list(d.values())), fmt(list(e.values())),
                     f"{diff[0]:+.1f} ± {diff[1]:.1f}" if diff else "–",
                     f"{statistics.mean(ld.values()):.3f}" if ld else "–",
                     f"{statistics.mean(le.values()):.3f}" if le else "–",
                     fmt(box), fmt(unif), f"{box_l1:.3f} / {unif_l1:.3f}"]
            if union:
                rd, re_ = right.get((noise, "default"), {}), right.get((noise, "eiv"), {})
                cells.append(f"{sum(rd.values())}/{len(rd)} / {sum(re_.values())}/{len(re_)}")
            print(f"| {noise:g} | " + " | ".join(cells) + " |")
        print()


if __name__ == "__main__":
    main()
