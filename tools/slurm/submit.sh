#!/bin/bash
# Submits a fieldpilot eval run to Slurm as a job array of N shards and a merge that starts
# when all succeeded. Nothing in fieldpilot knows about Slurm: this script only calls sbatch.
#
#   tools/slurm/submit.sh --shards N --run DIR [--merged DIR] [--bin PATH] [SBATCH OPTIONS...] -- EVAL ARGS...
#   tools/slurm/submit.sh --resubmit --run DIR [...]   # only the shards `eval status --missing` lists
#
# SBATCH OPTIONS (e.g. --partition=cpu --time=02:00:00 --cpus-per-task=4) go to both jobs.
# DIR must be on a file system every node sees. Prints the two job ids.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
shards="" run="" merged="" bin="${FP_BIN:-}" resubmit=0 sbatch_opts=() eval_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --shards) shards="$2"; shift 2 ;;
    --run) run="$2"; shift 2 ;;
    --merged) merged="$2"; shift 2 ;;
    --bin) bin="$2"; shift 2 ;;
    --resubmit) resubmit=1; shift ;;
    --) shift; eval_args=("$@"); break ;;
    *) sbatch_opts+=("$1"); shift ;;
  esac
done
[ -n "$run" ] || { echo "submit.sh: --run DIR is required" >&2; exit 2; }
bin="${bin:-$(command -v fieldpilot || true)}"
[ -x "$bin" ] || { echo "submit.sh: no fieldpilot binary (--bin PATH or FP_BIN)" >&2; exit 2; }
run="$(mkdir -p "$run" && cd "$run" && pwd)"
merged="${merged:-$run/merged}"
mkdir -p "$run/slurm" "$merged"
if [ "$resubmit" = 1 ]; then
  [ -f "$run/slurm/args" ] && [ -f "$run/slurm/shards" ] || { echo "submit.sh: $run was not submitted by submit.sh" >&2; exit 2; }
  shards="$(cat "$run/slurm/shards")"
  array="$("$bin" eval status "$run" --missing)"
  if [ -z "$array" ]; then echo "submit.sh: nothing to resubmit in $run" >&2; exit 0; fi
  case "$array" in *" "*) echo "submit.sh: $run holds several tables; resubmit them one by one" >&2; exit 2 ;; esac
else
  [ -n "$shards" ] && [ "${#eval_args[@]}" -gt 0 ] || { echo "submit.sh: --shards N and -- EVAL ARGS are required" >&2; exit 2; }
  printf '%s\n' "${eval_args[@]}" > "$run/slurm/args"
  echo "$shards" > "$run/slurm/shards"
  array="1-$shards"
fi
export FP_BIN="$bin" FP_RUN="$run" FP_SHARDS="$shards" FP_MERGED="$merged"
cd "$run/slurm"
shard_job="$(sbatch --parsable --export=ALL --array="$array" "${sbatch_opts[@]}" "$here/eval_shard.sbatch")"
merge_job="$(sbatch --parsable --export=ALL --dependency="afterok:${shard_job%%;*}" "${sbatch_opts[@]}" "$here/merge.sbatch")"
echo "shards $shard_job (array $array), merge $merge_job into $merged"
