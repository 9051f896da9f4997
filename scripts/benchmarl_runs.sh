#!/usr/bin/env bash
# Run scripts/benchmarl_compare.py for several algorithms, ONE AT A TIME (the machine is shared),
# writing results/benchmarl/<algo>_f<frames>_s<seed>.json and a .log beside it with `uptime`
# before and after each run.
#
#   nohup scripts/benchmarl_runs.sh 60000 0 mappo qmix maddpg > /tmp/benchmarl_runs.log 2>&1 &
#   EXTRA="--eval-episodes 100" scripts/benchmarl_runs.sh 300000 0 mappo
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-/work/benchmarl-venv}"
frames="$1"; seed="$2"; shift 2
out="$root/results/benchmarl"
mkdir -p "$out"
for algo in "$@"; do
    base="$out/${algo}_f${frames}_s${seed}"
    {
        echo "start $(date -u +%FT%TZ) uptime: $(uptime)"
        # shellcheck disable=SC2086
        "$venv/bin/python" "$root/scripts/benchmarl_compare.py" --algo "$algo" --frames "$frames" \
            --seed "$seed" --out "$base.json" ${EXTRA:-} > /dev/null
        echo "end $(date -u +%FT%TZ) uptime: $(uptime)"
    } > "$base.log" 2>&1 || echo "benchmarl_runs: $algo failed, see $base.log" >&2
done
