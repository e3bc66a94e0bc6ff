#!/usr/bin/env bash
# batch vs a serial shell loop of `volbrick convert`, in the same run (docs/performance.md).
# Not run in CI. usage: bench/batch_bench.sh [WORKDIR]   (default /tmp/vbk-batch-bench; ~5 GiB)
#   SMALL=200 LARGE=8 DICOM_DIRS=2000 to change the counts.
# Measures with /usr/bin/time -v (apt-get install time if it is missing): wall time, CPU
# utilisation, peak RSS; then the discovery time of a tree of DICOM_DIRS × 10 DICOM files
# (header scan only: batch --dry-run, page cache warm), and peak RSS against the memory estimate.
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-/tmp/vbk-batch-bench}
SMALL=${SMALL:-200}
LARGE=${LARGE:-8}
DICOM_DIRS=${DICOM_DIRS:-2000}
[ -x /usr/bin/time ] || { apt-get update -qq && apt-get install -y -qq time; }
cargo build --release --quiet
cargo build --release --quiet --example gen_ct
V=$PWD/target/release/volbrick
G=$PWD/target/release/examples/gen_ct
mkdir -p "$W"
nrrd() { # nrrd OUT NX NY NZ: a gen_ct volume with an attached NRRD header
  local out=$1 nx=$2 ny=$3 nz=$4
  "$G" "$out.raw" "$nx" "$ny" "$nz"
  { printf 'NRRD0004\ntype: int16\ndimension: 3\nsizes: %s %s %s\nspacings: 0.8 0.8 1.5\nencoding: raw\nendian: little\n\n' "$nx" "$ny" "$nz"; cat "$out.raw"; } > "$out"
  rm -f "$out.raw"
}
if [ ! -f "$W/.small-done" ]; then
  rm -rf "$W/small"; mkdir -p "$W/small"
  nrrd "$W/small/proto.nrrd" 64 64 40
  for i in $(seq -w 1 "$SMALL"); do
    mkdir -p "$W/small/p$((10#$i % 20))"
    cp "$W/small/proto.nrrd" "$W/small/p$((10#$i % 20))/s$i.nrrd"
  done
  rm "$W/small/proto.nrrd"; touch "$W/.small-done"
fi
if [ ! -f "$W/.large-done" ]; then
  rm -rf "$W/large"; mkdir -p "$W/large"
  nrrd "$W/large/proto.nrrd" 512 512 512       # 256 MiB of voxels
  for i in $(seq 1 "$LARGE"); do cp "$W/large/proto.nrrd" "$W/large/v$i.nrrd"; done
  rm "$W/large/proto.nrrd"; touch "$W/.large-done"
fi
measure() { # measure LABEL CMD...: one line of wall s, CPU %, peak RSS MiB
  local label=$1; shift
  # Warm page cache for both contenders (the machine is shared: caches are never dropped).
  cat "$W"/"$SET"/*/*.nrrd "$W"/"$SET"/*.nrrd > /dev/null 2>&1 || true
  /usr/bin/time -v "$@" 2> "$W/time.txt" > /dev/null
  local wall cpu rss
  wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {n=split($2,a,":"); s=0; for(i=1;i<=n;i++) s=s*60+a[i]; print s}' "$W/time.txt")
  cpu=$(awk -F': ' '/Percent of CPU/ {print $2}' "$W/time.txt")
  rss=$(awk -F': ' '/Maximum resident/ {printf "%.0f", $2/1024}' "$W/time.txt")
  printf '%-28s wall %7.2f s  CPU %5s  peak RSS %5s MiB\n' "$label" "$wall" "$cpu" "$rss"
  echo "$wall" > "$W/last_wall"
}
loop() { # loop SET OUT: the shell loop users write today
  local set=$1 out=$2 f o
  rm -rf "$out"
  find "$W/$set" -name '*.nrrd' | sort | while read -r f; do
    o="$out/${f#"$W/$set/"}"; o="${o%.nrrd}.vbk"
    mkdir -p "$(dirname "$o")"
    "$V" convert "$f" -o "$o" -q
  done
}
export -f loop; export V W
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) cores"
for SET in small large; do
  export SET
  echo "== $SET ($(find "$W/$SET" -name '*.nrrd' | wc -l) inputs, $(du -sh "$W/$SET" | cut -f1))"
  for round in 1 2; do
    measure "loop of convert (r$round)" bash -c "loop $SET $W/out-loop"
    lw=$(cat "$W/last_wall")
    rm -rf "$W/out-batch"
    measure "batch --jobs auto (r$round)" "$V" batch "$W/$SET" -o "$W/out-batch" --jobs auto -q
    bw=$(cat "$W/last_wall")
    echo "  speed-up loop/batch: $(echo "scale=2; $lw / $bw" | bc)"
  done
  # Same bytes as the loop's outputs except the fingerprint: sizes agree within the key's bytes.
  echo "  output bytes: loop $(find "$W/out-loop" -name '*.vbk' -printf '%s\n' | awk '{s+=$1} END {print s}'), batch $(find "$W/out-batch" -name '*.vbk' -printf '%s\n' | awk '{s+=$1} END {print s}') (each batch output holds its fingerprint)"
  echo "  max-memory default: $(awk '/MemTotal/ {printf "%.1f GiB", $2/2/1048576}' /proc/meminfo)"
done
# A budget that holds one large item at a time: peak RSS stays within it.
SET=large; export SET; rm -rf "$W/out-batch"
measure "batch --max-memory 300M" "$V" batch "$W/large" -o "$W/out-batch" --max-memory 300M
grep -c "waited for memory" "$W/out-batch/batch-report.jsonl" | sed 's/^/  report lines with "waited for memory": /'
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"

# Discovery: DICOM_DIRS folders of the 10-slice fixture series, each with its own
# SeriesInstanceUID (same length, last digits replaced), header scan only.
if [ ! -f "$W/.dicom-done" ]; then
  rm -rf "$W/dicom"; mkdir -p "$W/dicom"
  python3 - "$W/dicom" "$DICOM_DIRS" fixtures/dicom/series/ct_shuffled <<'PY'
import os, sys, glob
out, n, src = sys.argv[1], int(sys.argv[2]), sys.argv[3]
uid = b"1.2.826.0.1.3680043.8.498.43304702180199023226586761242091889070"
files = [(os.path.basename(f), open(f, "rb").read()) for f in sorted(glob.glob(src + "/*.dcm"))]
assert all(uid in b for _, b in files)
for i in range(n):
    d = os.path.join(out, f"study{i // 100:03d}", f"series{i:05d}")
    os.makedirs(d)
    new = uid[:-6] + b"%06d" % i
    for name, b in files:
        open(os.path.join(d, name), "wb").write(b.replace(uid, new))
PY
  touch "$W/.dicom-done"
fi
n=$(find "$W/dicom" -name '*.dcm' | wc -l)
/usr/bin/time -v "$V" batch "$W/dicom" -o "$W/out-dicom" --dry-run --json 2> "$W/time.txt" > "$W/dicom-plan.jsonl"
echo "discovery, first run after writing the tree: $n DICOM files, $(grep -c '"dicom"' "$W/dicom-plan.jsonl") series: $(awk -F': ' '/Elapsed/ {print $2}' "$W/time.txt") wall, peak RSS $(awk -F': ' '/Maximum resident/ {printf "%.0f", $2/1024}' "$W/time.txt") MiB"
/usr/bin/time -v "$V" batch "$W/dicom" -o "$W/out-dicom" --dry-run --json 2> "$W/time.txt" > /dev/null
echo "discovery, warm cache: $(awk -F': ' '/Elapsed/ {print $2}' "$W/time.txt") wall, peak RSS $(awk -F': ' '/Maximum resident/ {printf "%.0f", $2/1024}' "$W/time.txt") MiB"

# The memory estimate against convert's real peak RSS.
mkdir -p "$W/mem"
for spec in "64 64 40 64" "512 512 512 64" "512 512 512 128" "1024 1024 96 64" "1024 1024 96 32" "2048 2048 40 64"; do
  set -- $spec
  f="$W/mem/v$1x$2x$3.nrrd"
  [ -f "$f" ] || nrrd "$f" "$1" "$2" "$3"
  est=$("$V" batch "$W/mem" -o "$W/mem-out" --dry-run --json --brick-size "$4" | python3 -c "
import json,sys
for l in sys.stdin:
    v=json.loads(l)
    if v.get('input','').endswith('v$1x$2x$3.nrrd'): print(v['memory_estimate']//1048576)")
  /usr/bin/time -v "$V" convert "$f" -o "$W/mem/out.vbk" --brick-size "$4" -q --force 2> "$W/time.txt"
  rss=$(awk -F': ' '/Maximum resident/ {printf "%.0f", $2/1024}' "$W/time.txt")
  echo "memory: $1×$2×$3 i16 brick $4: peak RSS $rss MiB, estimate $est MiB"
done
