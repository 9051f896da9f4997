#!/usr/bin/env bash
# Submit a suite to SLURM: an array of N shard tasks, then the merge once all succeeded.
#
#   scripts/slurm/submit.sh SUITE.toml OUT N [extra sbatch flags...]
#
# Needs the release binary (cargo build --release --bin eftb) on a path every node sees.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
suite="$(realpath "$1")"; out="$(realpath -m "$2")"; n="$3"; shift 3
eftb="${EFTB:-$root/target/release/eftb}"
[ -x "$eftb" ] || { echo "submit: no $eftb (cargo build --release --bin eftb)" >&2; exit 1; }
"$eftb" suite run "$suite" --out "$out/shards/0" --dry-run >/dev/null   # validate before queueing
mkdir -p "$out"
export SUITE="$suite" OUT="$out" SHARDS="$n" EFTB="$eftb"
array=$(sbatch --parsable --export=ALL --chdir="$out" --array=0-$((n - 1)) "$@" "$here/suite.sbatch")
merge=$(sbatch --parsable --export=ALL --chdir="$out" --dependency=afterok:"$array" "$here/merge.sbatch")
echo "submitted shards $array (0..$((n - 1))) and merge $merge; report: $out/report/report.html"
