#!/bin/bash
# The merge of a sharded fieldpilot eval run, submitted by tools/slurm/submit.sh to start
# after every shard succeeded (--dependency=afterok). FP_BIN, FP_RUN as for eval_shard.sbatch;
# FP_MERGED is where the tables go.
#SBATCH --job-name=fp-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=%x-%j.out
set -euo pipefail
: "${FP_BIN:?}" "${FP_RUN:?}" "${FP_MERGED:?}"
"$FP_BIN" eval status "$FP_RUN"
exec "$FP_BIN" eval merge "$FP_RUN" --out "$FP_MERGED"
