#!/usr/bin/env bash
# Build the `eftb` Python package (bindings/python: pyo3 + maturin, an abi3 wheel for
# CPython >= 3.9) and install it into the venv.
#
#   scripts/build-wheel.sh              # ./.venv (made by scripts/setup-python.sh)
#   VENV=/some/where scripts/build-wheel.sh
#   NO_INSTALL=1 scripts/build-wheel.sh # only build: bindings/python/target/wheels/eftb-*.whl
#   PROFILE=dev scripts/build-wheel.sh  # the dev profile (opt-level 1), as CI builds it
#
# PROFILE is a cargo profile (default `release`). CI builds `dev` with CARGO_TARGET_DIR set to
# the workspace's target: that profile equals the workspace's test profile, so the build reuses
# every dependency the tests compiled (minutes less than a release build on two cores).
#
# One release build (cargo's own incremental cache in bindings/python/target makes a rebuild
# with no change take seconds). `pip install ./bindings/python` works too: it builds the same
# wheel in pip's isolated build environment (downloading maturin).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-$root/.venv}"
crate="$root/bindings/python"
out="$crate/target/wheels"

if [ ! -x "$venv/bin/python" ]; then
    echo "build-wheel: no venv at $venv; run scripts/setup-python.sh first" >&2
    exit 1
fi
export PIP_DISABLE_PIP_VERSION_CHECK=1
"$venv/bin/python" -m pip install --quiet -r "$crate/requirements.txt"

rm -f "$out"/eftb-*.whl
profile="${PROFILE:-release}"
"$venv/bin/maturin" build --profile "$profile" --quiet --manifest-path "$crate/Cargo.toml" \
    --interpreter "$venv/bin/python" --out "$out"
wheel="$(ls "$out"/eftb-*.whl)"
echo "build-wheel: $wheel"
if [ -z "${NO_INSTALL:-}" ]; then
    "$venv/bin/python" -m pip install --quiet --no-deps --force-reinstall "$wheel"
    "$venv/bin/python" -c "import eftb; print('build-wheel: eftb', eftb.__version__, 'installed,', len(eftb.list_envs()), 'environments')"
fi
