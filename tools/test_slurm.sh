#!/bin/bash
# Opt-in (not in tools/test.sh): fieldpilot's sharded eval on a real Slurm.
#
#   FP_SLURM=1 bash tools/test_slurm.sh
#
# Installs Slurm and munge from the distribution's packages (Debian/Ubuntu, as root) when
# they are missing, starts a one-node cluster on loopback (munged, slurmctld, slurmd, all
# with their files in a scratch directory, on free ports; no cgroups, no accounting), submits
# a sharded Table 2 and a three-value sweep as job arrays through tools/slurm/submit.sh with
# the merges as dependent jobs, resubmits a shard that is made to go missing, and checks every
# merged file against an unsharded run of the same command, byte for byte (the markdown but
# for its provenance line). Every daemon it started is stopped on exit.
set -euo pipefail
[ "${FP_SLURM:-0}" = 1 ] || { echo "test_slurm.sh: opt-in; run with FP_SLURM=1" >&2; exit 0; }
root="$(cd "$(dirname "$0")/.." && pwd)"
t0=$(date +%s)
if ! command -v slurmctld > /dev/null || ! command -v munged > /dev/null; then
  [ "$(id -u)" = 0 ] || { echo "test_slurm.sh: Slurm is not installed and this is not root" >&2; exit 1; }
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge > /dev/null
fi
bin="$root/target/release/fieldpilot"
[ -x "$bin" ] || (cd "$root" && cargo build --release --locked -q)
d="$(mktemp -d /tmp/fp-slurm.XXXXXX)"
chmod 755 "$d"
pids=()
cleanup() {
  scancel --quiet --user="$(id -un)" 2> /dev/null || true
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done
  for f in "$d"/slurmd.pid "$d"/slurmctld.pid "$d"/munged.pid; do
    [ -f "$f" ] && kill "$(cat "$f")" 2> /dev/null || true
  done
  sleep 1
  echo "test_slurm.sh: daemons stopped; files in $d"
}
trap cleanup EXIT
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
ctl_port=$(free_port)
node_port=$(free_port)
user="$(id -un)"

# munge, with its own key and socket.
mkdir -m 700 "$d/munge"
dd if=/dev/urandom of="$d/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$d/munge/munge.key"
munged --force --key-file="$d/munge/munge.key" --socket="$d/munge/munge.sock" \
  --pid-file="$d/munged.pid" --log-file="$d/munged.log" --seed-file="$d/munge/seed"

# One node, one partition, on loopback.
mkdir -p "$d/state" "$d/spool"
cat > "$d/slurm.conf" << CONF
ClusterName=fieldpilot-test
SlurmctldHost=$(hostname -s)(127.0.0.1)
SlurmctldPort=$ctl_port
SlurmdPort=$node_port
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$d/munge/munge.sock
StateSaveLocation=$d/state
SlurmdSpoolDir=$d/spool
SlurmctldPidFile=$d/slurmctld.pid
SlurmdPidFile=$d/slurmd.pid
SlurmctldLogFile=$d/slurmctld.log
SlurmdLogFile=$d/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
NodeName=fpnode NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=test Nodes=fpnode Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$d/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF" -N fpnode
up_by=$(( $(date +%s) + 60 ))
while [ "$(date +%s)" -lt "$up_by" ]; do
  timeout 5 sinfo -h -o %t 2> /dev/null | grep -q idle && break
  sleep 1
done
sinfo -h -o %t | grep -q idle || { echo "test_slurm.sh: the node never came up"; tail "$d"/*.log; exit 1; }
echo "test_slurm.sh: one-node Slurm up ($(sinfo --version)), controller on 127.0.0.1:$ctl_port"

# Waits for jobs to leave the queue (10 min at most).
wait_jobs() {
  local by=$(( $(date +%s) + 600 ))
  while [ "$(date +%s)" -lt "$by" ]; do
    [ -z "$(timeout 10 squeue -h -j "$1" 2> /dev/null)" ] && return 0
    sleep 1
  done
  echo "test_slurm.sh: jobs $1 still queued after 10 min"; squeue; exit 1
}
same() { # unsharded dir, merged dir, table name
  for f in "$3"_trials.jsonl "$3"_trials.csv "$3"_scr.svg; do
    cmp "$1/$f" "$2/$f" || { echo "test_slurm.sh: $3: $f differs"; exit 1; }
  done
  cmp <(tail -n +2 "$1/$3.md") <(tail -n +2 "$2/$3.md") || { echo "test_slurm.sh: $3.md differs"; exit 1; }
}
submit() { bash "$root/tools/slurm/submit.sh" --bin "$bin" "$@"; }
ids() { sed -E 's/^shards ([0-9]+).*merge ([0-9]+).*/\1,\2/'; }

# 1. A sharded Table 2 (5 shards) against the same command unsharded.
table2=(--table 2 --trials 30 --seed 11)
"$bin" eval "${table2[@]}" --out "$d/one" > /dev/null 2>&1
out="$(submit --shards 5 --run "$d/run" -- "${table2[@]}")"
echo "test_slurm.sh: $out"
wait_jobs "$(echo "$out" | ids)"
same "$d/one" "$d/run/merged" table2
echo "test_slurm.sh: Table 2 merged from 5 array tasks == unsharded"

# 2. A shard gone missing: status lists it, a resubmit runs only it, the merge is whole again.
rm "$d/run/table2_trials.shard-3-of-5.jsonl" "$d/run/table2.shard-3-of-5.json"
rm -r "$d/run/merged"
[ "$("$bin" eval status "$d/run" --missing)" = 3 ] || { echo "test_slurm.sh: status --missing is not 3"; exit 1; }
out="$(submit --resubmit --run "$d/run")"
echo "test_slurm.sh: $out"
case "$out" in *"array 3)"*) ;; *) echo "test_slurm.sh: the resubmit was not of shard 3 alone"; exit 1 ;; esac
wait_jobs "$(echo "$out" | ids)"
same "$d/one" "$d/run/merged" table2
echo "test_slurm.sh: shard 3 resubmitted alone; merge == unsharded again"

# 3. A three-value sweep of one FP_* parameter, 3 shards.
sweep=(--table 4 --trials 12 --seed 5 --controller fieldpilot --sweep FP_LAMBDA=0.12,0.18,0.24)
"$bin" eval "${sweep[@]}" --out "$d/sweep-one" > /dev/null 2>&1
out="$(submit --shards 3 --run "$d/sweep" -- "${sweep[@]}")"
echo "test_slurm.sh: $out"
wait_jobs "$(echo "$out" | ids)"
same "$d/sweep-one" "$d/sweep/merged" table4
echo "test_slurm.sh: the sweep merged from 3 array tasks == unsharded"
echo "test_slurm.sh: passed in $(( $(date +%s) - t0 )) s"
