#!/usr/bin/env bash
# Real Slurm: `volbrick batch` as a 4-task job array on a one-node cluster on localhost.
#
# Installs Debian's slurm-wlm and munge when they are missing, starts munged, slurmctld and
# slurmd with a generated minimal slurm.conf (state, spool, logs and the munge socket in a
# temporary folder; proctrack/linuxproc, task/none: no cgroups), submits a job array over a
# small mixed archive, waits with a bounded timeout, and checks that the merged report equals
# an unsharded run, that every output is byte-identical, and that no item ran twice. Every
# daemon it started is stopped on exit (trap). Fails with a clear message, never skips.
#
# Usage: tests/slurm/run.sh [VOLBRICK_BINARY]   (default: target/release, else target/debug)
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
REPO=$(cd "$HERE/../.." && pwd)
FIX="$REPO/fixtures"
VOLBRICK=${1:-}
if [ -z "$VOLBRICK" ]; then
  for c in "$REPO/target/release/volbrick" "$REPO/target/debug/volbrick"; do
    if [ -x "$c" ]; then VOLBRICK=$c; break; fi
  done
fi
if [ -z "$VOLBRICK" ] || [ ! -x "$VOLBRICK" ]; then
  echo "slurm test: no volbrick binary (build it first: cargo build --release)" >&2
  exit 1
fi
VOLBRICK=$(cd "$(dirname "$VOLBRICK")" && pwd)/$(basename "$VOLBRICK")
TIMEOUT=${SLURM_TEST_TIMEOUT:-180}
fail() { echo "slurm test: FAILED: $*" >&2; exit 1; }
t_start=$(date +%s)

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
  || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
  echo "slurm test: installing slurm-wlm and munge from Debian"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq || fail "apt-get update failed (slurm-wlm and munge are needed)"
  apt-get install -y -qq slurm-wlm munge >/dev/null \
    || fail "apt-get install slurm-wlm munge failed"
fi

WORK=$(mktemp -d /tmp/volbrick-slurm.XXXXXX)
PIDS=()
cleanup() {
  local rc=$?
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${PIDS[@]}"; do
    for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$p" 2>/dev/null || true
  done
  if [ $rc -ne 0 ]; then
    for f in "$WORK"/*.log "$WORK"/logs/*; do
      [ -f "$f" ] && { echo "---- $f"; tail -n 30 "$f"; } >&2
    done
  fi
  rm -rf "$WORK"
  exit $rc
}
trap cleanup EXIT INT TERM

# --- munge, with its own key and socket ---
mkdir -p "$WORK/state" "$WORK/spool" "$WORK/logs"
chmod 700 "$WORK"
head -c 1024 /dev/urandom > "$WORK/munge.key"
chmod 400 "$WORK/munge.key"
SOCK="$WORK/munge.sock"
munged --force --foreground --key-file="$WORK/munge.key" --socket="$SOCK" \
  --pid-file="$WORK/munged.pid" --log-file="$WORK/munged.log" --seed-file="$WORK/munged.seed" \
  >"$WORK/munged.out" 2>&1 &
PIDS+=($!)
for _ in $(seq 100); do [ -S "$SOCK" ] && break; sleep 0.1; done
[ -S "$SOCK" ] || fail "munged did not start (no socket $SOCK; see munged.log)"

# --- a one-node cluster on localhost ---
HOST=$(hostname -s)
BASEPORT=$(( 20000 + ($$ % 5000) * 2 ))
CONF="$WORK/slurm.conf"
cat > "$CONF" <<CONF
ClusterName=volbrick-test
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$BASEPORT
SlurmdPort=$((BASEPORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$SOCK
CredType=cred/munge
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/slurmctld.log
SlurmdLogFile=$WORK/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=1 State=UNKNOWN
PartitionName=test Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$CONF"
slurmctld -D -c -f "$CONF" >"$WORK/slurmctld.out" 2>&1 &
PIDS+=($!)
slurmd -D -f "$CONF" >"$WORK/slurmd.out" 2>&1 &
PIDS+=($!)
ready=""
for _ in $(seq 120); do
  state=$(sinfo -h -o %T 2>/dev/null | head -n1 || true)
  case "$state" in idle*|mix*|alloc*) ready=1; break ;; esac
  sleep 0.5
done
[ -n "$ready" ] || fail "the Slurm daemons could not start on this machine (node state: \
'${state:-none}'); see slurmctld.log and slurmd.log below"
echo "slurm test: cluster up ($(sinfo -h -o '%P %D %T %C'))"

# --- a small mixed archive ---
A="$WORK/archive"
mkdir -p "$A/dicom/two" "$A/dicom/split/p1" "$A/dicom/split/p2" "$A/nrrd" "$A/mha" "$A/nii" "$A/stack"
cp "$FIX"/dicom/series/two_series/a/* "$FIX"/dicom/series/two_series/b/* "$A/dicom/two/"
i=0
for f in $(ls "$FIX"/dicom/series/ct_shuffled/*.dcm | sort); do
  if [ $i -lt 5 ]; then cp "$f" "$A/dicom/split/p1/"; else cp "$f" "$A/dicom/split/p2/"; fi
  i=$((i + 1))
done
cp "$FIX/nrrd/pynrrd_raw_i16.nrrd" "$A/nrrd/attached.nrrd"
cp "$FIX/nrrd/pynrrd_detached.nhdr" "$FIX/nrrd/pynrrd_detached.raw" "$A/nrrd/"
cp "$FIX/nrrd/pynrrd_big_u16.nrrd" "$A/nrrd/"
cp "$FIX/metaimage/sitk_i16.mha" "$FIX/metaimage/sitk_f32.mha" "$A/mha/"
cp "$FIX/nifti/nib_i32.nii.gz" "$FIX/nifti/nib_i8.nii" "$A/nii/"
cp "$FIX"/tiff/slices/*.tif "$A/stack/"
echo "not a scan" > "$A/notes.txt"

# --- the unsharded reference ---
"$VOLBRICK" batch "$A" -o "$WORK/whole" -q || fail "the unsharded batch failed"

# --- the job array ---
cat > "$WORK/job.sh" <<JOB
#!/bin/bash
#SBATCH --job-name=volbrick-batch
#SBATCH --array=0-3
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --output=$WORK/logs/task-%a.out
# K and N come from SLURM_ARRAY_TASK_ID/MIN/COUNT.
exec "$VOLBRICK" batch "$A" -o "$WORK/sharded" --jobs 1
JOB
jobid=$(sbatch --parsable "$WORK/job.sh") || fail "sbatch refused the job array"
jobid=${jobid%%;*}
echo "slurm test: submitted job array $jobid (4 tasks)"
deadline=$(( $(date +%s) + TIMEOUT ))
while squeue -h -j "$jobid" 2>/dev/null | grep -q .; do
  [ "$(date +%s)" -lt "$deadline" ] || { scancel "$jobid" || true; fail "job array $jobid still running after ${TIMEOUT}s"; }
  sleep 1
done
for k in 0 1 2 3; do
  [ -f "$WORK/logs/task-$k.out" ] || fail "array task $k left no log (did it run?)"
  [ -f "$WORK/sharded/batch-report.$k-of-4.jsonl" ] || fail "array task $k wrote no report"
done

# --- checks ---
"$VOLBRICK" batch-report "$WORK/sharded" || fail "batch-report of the job array is not complete"
"$VOLBRICK" batch-report "$WORK/whole" --json > "$WORK/whole.json"
"$VOLBRICK" batch-report "$WORK/sharded" --json > "$WORK/sharded.json"
python3 - "$WORK" <<'PY' || fail "the job array's result differs from the unsharded run"
import json, sys, glob, os, collections
w = sys.argv[1]
whole = json.load(open(f"{w}/whole.json"))
shard = json.load(open(f"{w}/sharded.json"))
def items(m):
    return sorted((l["key"], l["output"], l["status"]) for l in m["items"])
assert items(whole) == items(shard), (items(whole), items(shard))
assert whole["counts"] == shard["counts"], (whole["counts"], shard["counts"])
assert shard["converted_more_than_once"] == {}, shard["converted_more_than_once"]
runs = collections.Counter()
for f in glob.glob(f"{w}/sharded/batch-report.*-of-4.jsonl"):
    for line in open(f):
        runs[json.loads(line)["key"]] += 1
twice = [k for k, n in runs.items() if n != 1]
assert not twice, f"items in more than one report line: {twice}"
used = {l["shard"] for l in shard["items"] if l["status"] == "done"}
assert len(used) >= 2, f"all work landed on one shard: {used}"
for l in whole["items"]:
    if l["status"] != "done":
        continue
    a = open(f"{w}/whole/{l['output']}", "rb").read()
    b = open(f"{w}/sharded/{l['output']}", "rb").read()
    assert a == b, f"{l['output']} differs"
print(f"slurm test: {len(whole['items'])} items, {whole['counts']}, shards used {sorted(used)}")
PY
echo "slurm test: OK in $(( $(date +%s) - t_start )) s"
