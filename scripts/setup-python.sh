#!/usr/bin/env bash
# Create (or update) the Python virtual environment the eftb-python bridge uses.
#
#   scripts/setup-python.sh            # creates ./.venv at the repository root
#   VENV=/some/where scripts/setup-python.sh
#
# The bridge finds the environment through $VIRTUAL_ENV when it is set, else ./.venv (searched
# from the working directory upwards). The interpreter that creates the venv must be the one
# pyo3 builds against (python3 on PATH, or $PYO3_PYTHON): same major.minor version.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-$root/.venv}"
python="${PYO3_PYTHON:-python3}"

if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup-python: '$python' not found; install CPython 3.10+ or set PYO3_PYTHON" >&2
    exit 1
fi

if [ ! -x "$venv/bin/python" ]; then
    echo "setup-python: creating $venv with $("$python" --version 2>&1)"
    "$python" -m venv "$venv"
fi

# Quiet, reproducible installs: exact pins, no version check chatter.
export PIP_DISABLE_PIP_VERSION_CHECK=1
"$venv/bin/python" -m pip install --quiet -r "$root/requirements-python.txt"
# The statistics check (tests/stats_python.rs): rliable, statsmodels, marl-eval.
"$venv/bin/python" -m pip install --quiet -r "$root/requirements-stats.txt"
"$venv/bin/python" -m pip install --quiet --no-deps id-marl-eval==0.0.4
# The smax/<map> backends: jaxmarl 0.2.0 and jax on the CPU (--no-deps: see the file's header).
"$venv/bin/python" -m pip install --quiet --no-deps -r "$root/requirements-smax.txt"

# Fail early, with the versions, if anything the bridge imports is missing.
SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy "$venv/bin/python" - <<'PY'
import importlib.metadata as m
import sys
for name in ("pettingzoo", "mpe2", "highway-env", "gymnasium", "numpy", "rliable", "id-marl-eval"):
    print(f"setup-python: {name} {m.version(name)}")
import mpe2.simple_spread_v3, highway_env  # noqa: F401  (import check)
print(f"setup-python: ok ({sys.version.split()[0]} at {sys.prefix})")
PY
# The SMAX import check (jaxmarl prints a line on import; it goes to /dev/null).
JAX_PLATFORMS=cpu "$venv/bin/python" -c "import jaxmarl.environments.smax" >/dev/null
JAX_PLATFORMS=cpu "$venv/bin/python" -c "import importlib.metadata as m
print('setup-python: jaxmarl', m.version('jaxmarl'), 'jax', m.version('jax'))"
"$venv/bin/python" "$root/scripts/check_stats.py" --imports
# The sumo/ backends (issue 14): the SUMO binaries in the eclipse-sumo wheel, and TraCI.
"$venv/bin/python" - <<'PY'
import importlib.metadata as m, os, sumo, traci  # noqa: F401  (import check)
b = os.path.join(sumo.SUMO_HOME, "bin")
assert all(os.access(os.path.join(b, n), os.X_OK) for n in ("sumo", "netconvert")), b
print(f"setup-python: eclipse-sumo {m.version('eclipse-sumo')}, traci {m.version('traci')}")
PY
