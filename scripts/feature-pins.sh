#!/usr/bin/env bash
# Lists the shared dependencies that the CI's builds resolve with different feature sets (each
# difference rebuilds every crate above that dependency once more). Prints nothing when
# feature-pins/Cargo.toml covers them all. Needs a nightly toolchain (`--unit-graph`) and the venv
# of scripts/setup-python.sh (the `python` feature). Run by hand after a dependency change.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
export PYO3_PYTHON="${PYO3_PYTHON:-$root/.venv/bin/python}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
graph() { # name, cargo test arguments: one "package features" line per library unit
    local name="$1"; shift
    cargo +nightly test "$@" --no-run --unit-graph -Z unstable-options 2>/dev/null | python3 -c '
import json, sys
for u in json.load(sys.stdin)["units"]:
    if u["mode"] == "build" and "lib" in u["target"]["kind"] and u["platform"] is None:
        print(u["pkg_id"].split("#")[-1], ",".join(u["features"]))
' | sort -u > "$tmp/$name"
}
graph workspace --workspace
graph bridge -p eftb-python --features python
graph harness -p eft-bench --features python --lib
graph package --manifest-path bindings/python/Cargo.toml
python3 - "$tmp" <<'PY'
import os, sys
d = sys.argv[1]
graphs = {}
for name in sorted(os.listdir(d)):
    g = {}
    for line in open(os.path.join(d, name)):
        pkg, _, feats = line.rstrip("\n").partition(" ")
        g.setdefault(pkg, set()).add(feats)
    graphs[name] = g
ref = graphs.pop("workspace")
for name, g in graphs.items():
    for pkg in sorted(set(g) & set(ref)):
        if g[pkg] != ref[pkg] and not pkg.startswith("eft"):
            print(f"{pkg}: workspace {sorted(ref[pkg])} / {name} {sorted(g[pkg])}")
PY
