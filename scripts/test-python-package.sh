#!/usr/bin/env bash
# Run the eftb Python package's tests (bindings/python/tests) with the venv's pytest.
#
#   scripts/build-wheel.sh && scripts/test-python-package.sh [PYTEST ARGS...]
#
# Exits non-zero on any failure, and also when pytest collects no test at all (its exit code 5),
# so a suite that silently vanished cannot pass.
set -uo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-$root/.venv}"
cd "$root/bindings/python"
# From bindings/python the source folder python/eftb is not on sys.path, so the tests import the
# installed package (the wheel), native module included.
"$venv/bin/python" -m pytest -q -p no:cacheprovider tests "$@"
rc=$?
case $rc in
    0) ;;
    5) echo "test-python-package: pytest collected no test; failing" >&2; exit 1 ;;
    *) echo "test-python-package: pytest failed (exit $rc)" >&2; exit "$rc" ;;
esac
