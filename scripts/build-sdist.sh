#!/usr/bin/env bash
# Build the standalone source distribution of the `eftb` Python package (bindings/python), and
# check that pip builds and installs it.
#
#   scripts/build-sdist.sh               # bindings/python/target/sdist/eftb-*.tar.gz
#   CHECK=1 scripts/build-sdist.sh       # then: pip install it into a fresh venv and import it
#
# `maturin sdist` packs the crate with the path dependencies it builds from (the harness crate
# and envs/*, rewritten to paths inside the archive), so the tarball builds on its own with a
# Rust toolchain and pip (pip fetches maturin into its isolated build environment). Uses the
# maturin of ./.venv (scripts/build-wheel.sh installs it) or $MATURIN. The check is a full
# release build (minutes); CARGO_TARGET_DIR, when set, lets it reuse compiled dependencies.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
crate="$root/bindings/python"
out="$crate/target/sdist"
maturin="${MATURIN:-$root/.venv/bin/maturin}"
python="${PYTHON:-python3}"

if [ ! -x "$maturin" ]; then
    echo "build-sdist: no maturin at $maturin; run scripts/build-wheel.sh (or set MATURIN)" >&2
    exit 1
fi
rm -f "$out"/eftb-*.tar.gz
"$maturin" sdist --manifest-path "$crate/Cargo.toml" --out "$out"
sdist="$(ls "$out"/eftb-*.tar.gz)"
echo "build-sdist: $sdist ($(du -h "$sdist" | cut -f1))"

if [ -n "${CHECK:-}" ]; then
    tmp="$(mktemp -d)"
    trap 'rm -rf "$tmp"' EXIT
    "$python" -m venv "$tmp/venv"
    export PIP_DISABLE_PIP_VERSION_CHECK=1
    "$tmp/venv/bin/python" -m pip install --quiet "$sdist"
    # From outside the source tree, so the installed package (native module included) is used.
    (cd "$tmp" && "$tmp/venv/bin/python" -c "
import eftb
env = eftb.parallel_env('mpe/simple_spread')
obs, _ = env.reset(seed=0)
v = eftb.VecEnv('mpe/simple_spread', 4)
assert v.reset().shape == (4, 3, 18)
print('build-sdist: pip built and installed eftb', eftb.__version__, 'from the sdist:',
      len(eftb.list_envs()), 'environments; simple_spread steps')
")
fi
