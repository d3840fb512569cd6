#!/bin/bash
# One shard of a fieldpilot eval run: Slurm array task K runs `eval ... --shard K/N`.
# Submitted by tools/slurm/submit.sh, which writes $FP_RUN/slurm/args (the eval arguments,
# one per line) and sets FP_BIN (the fieldpilot binary), FP_RUN (the shards' --out) and
# FP_SHARDS (N). Every task runs with --resume: a resubmitted shard keeps the trials already
# in its records and flies only the rest.
#SBATCH --job-name=fp-eval
#SBATCH --cpus-per-task=1
#SBATCH --output=%x-%A_%a.out
set -euo pipefail
: "${FP_BIN:?}" "${FP_RUN:?}" "${FP_SHARDS:?}" "${SLURM_ARRAY_TASK_ID:?}"
mapfile -t args < "$FP_RUN/slurm/args"
exec "$FP_BIN" eval "${args[@]}" --out "$FP_RUN" --shard "$SLURM_ARRAY_TASK_ID/$FP_SHARDS" \
  --threads "${SLURM_CPUS_PER_TASK:-1}" --resume
