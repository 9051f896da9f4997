#!/usr/bin/env python3
"""Reference statistics for tests/stats_python.rs: the same data through scipy (incl. the
Wilcoxon signed-rank test), statsmodels, rliable and marl-eval. Reads a JSON request on stdin, writes a JSON answer on stdout.

    .venv/bin/python scripts/check_stats.py < request.json
    .venv/bin/python scripts/check_stats.py --imports      # only check that everything imports
"""
import contextlib
import json
import sys

import numpy as np
import pandas.util._decorators as _pd_decorators
import scipy.stats

# arch 7.2 (the newest arch rliable 1.2 accepts: arch 8 dropped the `random_state` keyword
# rliable passes) decorates a plotting method with pandas' private `deprecate_kwarg`, whose
# signature pandas 3 changed. Only that deprecation warning is lost: the decorator becomes the
# identity when pandas refuses arch's call. Nothing numerical is touched.
_deprecate_kwarg = _pd_decorators.deprecate_kwarg


def _tolerant_deprecate_kwarg(*args, **kwargs):
    try:
        return _deprecate_kwarg(*args, **kwargs)
    except TypeError:
        return lambda f: f


_pd_decorators.deprecate_kwarg = _tolerant_deprecate_kwarg

from rliable import library as rly  # noqa: E402
from rliable import metrics  # noqa: E402
from statsmodels.stats.multitest import multipletests  # noqa: E402
from marl_eval.utils.data_processing_utils import (  # noqa: E402
    create_matrices_for_rliable,
    data_process_pipeline,
)
from marl_eval.utils.diagnose_data_errors import DiagnoseData  # noqa: E402

if sys.argv[1:] == ["--imports"]:  # scripts/setup-python.sh checks that everything imports
    print("check_stats: rliable, statsmodels, marl-eval import")
    sys.exit(0)

req = json.load(sys.stdin)
out = {}

# The t interval, the tests and Holm (absent from a request on aggregates only).
if "a" in req:
    a, b = np.array(req["a"]), np.array(req["b"])
    lo, hi = scipy.stats.t.interval(0.95, len(a) - 1, loc=a.mean(), scale=scipy.stats.sem(a))
    out["t_interval"] = [lo, hi]
    w = scipy.stats.ttest_ind(a, b, equal_var=False)
    out["welch"] = {"t": float(w.statistic), "p": float(w.pvalue), "df": float(w.df)}
    r = scipy.stats.ttest_rel(a, b[: len(a)])
    out["paired"] = {"t": float(r.statistic), "p": float(r.pvalue)}
    out["holm"] = multipletests(req["p"], method="holm")[1].tolist()

x, y = np.array(req["x"]), np.array(req["y"])  # runs x tasks
out["iqm"] = float(metrics.aggregate_iqm(x))
out["mean"] = float(metrics.aggregate_mean(x))
out["poi"] = float(metrics.probability_of_improvement(x, y))
taus = np.array(req["taus"])
profiles, _ = rly.create_performance_profile({"x": x}, taus, reps=10)
out["profile"] = profiles["x"].tolist()
reps = req["reps"]
# rliable's stratified resampling draws from numpy's global generator.
np.random.seed(0)
rs = np.random.RandomState(0)
pts, cis = rly.get_interval_estimates(
    {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s), metrics.aggregate_mean(s)]), reps=reps,
    random_state=rs)
out["iqm_ci"] = cis["x"][:, 0].tolist()
out["mean_ci"] = cis["x"][:, 1].tolist()
_, cis = rly.get_interval_estimates(
    {"x,y": [x, y]}, metrics.probability_of_improvement, reps=reps, random_state=rs)
out["poi_ci"] = np.asarray(cis["x,y"]).ravel().tolist()

# Wilcoxon signed-rank tests with scipy's defaults, and medians, of each difference vector.
out["wilcoxon"] = []
for d in req.get("wilcoxon", []):
    w = scipy.stats.wilcoxon(np.array(d))
    out["wilcoxon"].append([float(w.statistic), float(w.pvalue), float(np.median(d))])

# Chance baselines of inference: E|U - c| for U uniform on [a, b], by scipy's own integration.
out["uniform_abs"] = [
    float(scipy.stats.uniform(loc=a, scale=b - a).expect(lambda u, c=c: abs(u - c)))
    for a, b, c in req.get("uniform_abs", [])
]

# marl-eval: its own pipeline must read our JSON and give back our scores as its matrices.
if "marl_eval" in req:
    raw = req["marl_eval"]
    env = req["marl_eval_env"]
    with contextlib.redirect_stdout(sys.stderr):  # marl-eval prints its verdicts
        checks = DiagnoseData(raw).check_data()
        processed = data_process_pipeline(raw_data=raw, metrics_to_normalize=[])
        if "extra" not in processed:
            raise SystemExit("marl-eval could not process the JSON")
        matrices, tensors = create_matrices_for_rliable(
            data_dictionary=processed, environment_name=env, metrics_to_normalize=[])
    out["marl_eval"] = {
        "valid": bool(all(all(v.values()) if isinstance(v, dict) else bool(v) for v in checks.values())),
        "return": {k: np.asarray(v).tolist() for k, v in matrices["mean_return"].items()},
        "steps": tensors["mean_return"][next(iter(tensors["mean_return"]))].shape[-1],
    }

json.dump(out, sys.stdout)
