#!/usr/bin/env bash
# Where `convert --codec none --no-fsync` spends its time (docs/performance.md, "At the I/O
# floor"): the builder's phases in wall time (VOLBRICK_TIMINGS=1), the process's wall and CPU
# (/usr/bin/time), CPU-seconds per stage from perf samples with DWARF call graphs
# (bench/perf_stages.py), and the bulk requests' alignment (strace, bench/iostats.py).
# Not run in CI. Needs perf and strace (apt-get install linux-perf strace).
# usage: bench/floor_profile.sh WORKDIR    (uses WORKDIR/ct512.raw from bench/floor_bench.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:?usage: bench/floor_profile.sh WORKDIR}
V=${VOLBRICK:-$PWD/target/release/volbrick}
HZ=4000
for t in perf strace; do
  command -v $t > /dev/null || { echo "floor_profile.sh: $t is needed (apt-get install linux-perf strace)" >&2; exit 1; }
done
[ -f "$W/ct512.raw" ] || { echo "floor_profile.sh: run bench/floor_bench.sh $W first (it writes ct512.raw)" >&2; exit 1; }
args=(convert "$W/ct512.raw" --dims 512,512,512 --type u16 -q --force --codec none --no-fsync -o "$W/profile.vbk")
cat "$W/ct512.raw" > /dev/null
for r in 1 2 3; do
  VOLBRICK_TIMINGS=1 /usr/bin/time -f "process: %e s wall, %U s user, %S s system, %M KiB peak" "$V" "${args[@]}"
done
perf record -q -F $HZ --call-graph dwarf,16384 -o "$W/perf.data" "$V" "${args[@]}" 2> /dev/null
perf script -i "$W/perf.data" 2> /dev/null > "$W/perf.txt"
python3 bench/perf_stages.py "$W/perf.txt" $HZ
strace -f -e trace=read,write,pread64,pwrite64 -o "$W/strace.txt" "$V" "${args[@]}"
python3 bench/iostats.py "$W/strace.txt"
