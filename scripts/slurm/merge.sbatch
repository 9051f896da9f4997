#!/usr/bin/env bash
# The merge step after every shard of suite.sbatch: joins OUT/shards/* into OUT and writes
# OUT/report/report.html.
#SBATCH --job-name=eftb-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=%x-%j.out
set -euo pipefail
: "${OUT:?}" "${SHARDS:?}" "${EFTB:?}"
dirs=()
for ((i = 0; i < SHARDS; i++)); do dirs+=("$OUT/shards/$i"); done
"$EFTB" suite merge "${dirs[@]}" --out "$OUT"
