#!/usr/bin/env bash
# One shard of a suite per array task. Submit through scripts/slurm/submit.sh, which also
# queues the merge (merge.sbatch) after every shard has finished:
#
#   scripts/slurm/submit.sh suites/paper.toml results/paper 16
#
# Environment (set by submit.sh): SUITE (the suite file), OUT (the merged folder; shards go to
# OUT/shards/<i>), SHARDS (N), EFTB (the eftb binary). A failed or killed task can be
# resubmitted as is: the shard resumes, skipping its finished runs.
#SBATCH --job-name=eftb-suite
#SBATCH --cpus-per-task=2
#SBATCH --output=%x-%A_%a.out
set -euo pipefail
: "${SUITE:?}" "${OUT:?}" "${SHARDS:?}" "${EFTB:?}"
i="${SLURM_ARRAY_TASK_ID:?run as an array job}"
"$EFTB" suite run "$SUITE" --out "$OUT/shards/$i" --shard "$i/$SHARDS" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}" --no-report
