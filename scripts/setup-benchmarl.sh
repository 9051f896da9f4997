#!/usr/bin/env bash
# Create (or update) the virtual environment for scripts/benchmarl_compare.py (BenchMARL 1.5.2 on
# PettingZoo 1.24.3's MPE), scripts/torchrl_mappo.py (torchrl's PettingZooWrapper on eftb) and
# scripts/bench_pymod.py --vmas (VMAS 1.5.2). It lives OUTSIDE the repository: torch from PyPI comes with its CUDA
# wheels (about 6 GB installed; the CPU-only index is not reachable here), none of it is committed.
#
#   scripts/setup-benchmarl.sh                      # creates /work/benchmarl-venv
#   VENV=/some/where scripts/setup-benchmarl.sh
#
# Only PyPI is used; every package is pinned in scripts/requirements-benchmarl.txt. Run by hand,
# outside CI.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-/work/benchmarl-venv}"
python="${PYTHON:-python3}"

if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup-benchmarl: '$python' not found; install CPython 3.11 or set PYTHON" >&2
    exit 1
fi
if [ ! -x "$venv/bin/python" ]; then
    echo "setup-benchmarl: creating $venv with $("$python" --version 2>&1)"
    "$python" -m venv "$venv"
fi

export PIP_DISABLE_PIP_VERSION_CHECK=1
"$venv/bin/python" -m pip install --quiet -r "$root/scripts/requirements-benchmarl.txt"
# The eftb package itself, from the wheel scripts/build-wheel.sh leaves (no dependencies: numpy,
# gymnasium and pettingzoo are pinned above).
wheel="$(ls "$root"/bindings/python/target/wheels/eftb-*.whl 2>/dev/null | head -n 1 || true)"
if [ -n "$wheel" ]; then
    "$venv/bin/python" -m pip install --quiet --no-deps --force-reinstall "$wheel"
else
    echo "setup-benchmarl: no eftb wheel yet (run scripts/build-wheel.sh, then this again);" \
        "torchrl_mappo.py and bench_pymod.py need it" >&2
fi

"$venv/bin/python" - <<'PY'
import importlib.metadata as m
import sys
for name in ("benchmarl", "torch", "torchrl", "tensordict", "pettingzoo", "numpy", "gymnasium",
             "vmas"):
    print(f"setup-benchmarl: {name} {m.version(name)}")
import benchmarl.experiment, pettingzoo.mpe.simple_spread_v3, vmas  # noqa: F401  (import check)
print(f"setup-benchmarl: ok ({sys.version.split()[0]} at {sys.prefix})")
PY
