#!/usr/bin/env bash
# The I/O-floor benchmark of docs/performance.md ("Conversion at the I/O floor"); not run in CI.
# Interleaved rounds of: a user-space direct copy of the input (dd bs=16M iflag=direct
# oflag=direct), `convert --codec none --no-fsync`, `convert` (zstd:3, fsync) and TensorStore
# writing the same pyramid; wall, user and system seconds and peak RSS of each process
# (/usr/bin/time), then medians and per-round ratios.
#
# usage: bench/floor_bench.sh WORKDIR [ROUNDS]      (needs ~6 GiB free in WORKDIR, 9 with BIG=1)
# env:   VOLBRICK   the binary to time (default target/release/volbrick)
#        BASE       a second volbrick binary (e.g. main's) timed in the same rounds
#        TS_PYTHON  a Python with tensorstore and numpy (pip install tensorstore numpy)
#        BIG=1      also a 1024³ u8 volume read from outside the page cache (the input's pages
#                   are dropped before every job with posix_fadvise, `dd iflag=nocache count=0`)
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:?usage: bench/floor_bench.sh WORKDIR [ROUNDS]}
R=${2:-5}
mkdir -p "$W"
V=${VOLBRICK:-$PWD/target/release/volbrick}
G=$PWD/target/release/examples/gen_ct
[ -x "$G" ] || cargo build --release --quiet --example gen_ct
[ -f "$W/ct512.raw" ] || "$G" "$W/ct512.raw" 512 512 512
[ -f "$W/ct1024z.raw" ] || "$G" "$W/ct1024z.raw" 512 512 1024
if [ "${BIG:-0}" = 1 ]; then
  [ -f "$W/u8_1024.raw" ] || "$G" "$W/u8_1024.raw" 1024 1024 1024 u8
fi
OUT="$W/results.tsv"
: > "$OUT"
# job VOLUME NAME COMMAND...: one timed process, a line "round volume name wall user sys rss_kib".
job() {
  local vol=$1 name=$2
  shift 2
  [ "$vol" = u8_1024 ] && dd if="$W/u8_1024.raw" iflag=nocache count=0 status=none
  /usr/bin/time -f "%e %U %S %M" -o "$W/time.txt" "$@" > "$W/stdout.txt" 2> /dev/null
  echo "$round $vol $name $(cat "$W/time.txt")" >> "$OUT"
  if [ "$name" = tensorstore ]; then
    # Its own time after the imports: "tensorstore: N levels in X s".
    echo "$round $vol tensorstore-inproc $(awk '{print $5}' "$W/stdout.txt") 0 0 0" >> "$OUT"
  fi
}
for round in $(seq 1 "$R"); do
  for vol in ct512 ct1024z; do
    in=$W/$vol.raw
    case $vol in ct512) d=512,512,512 ;; *) d=512,512,1024 ;; esac
    cat "$in" > /dev/null
    job $vol dd dd if="$in" of="$W/dd.out" bs=16M iflag=direct oflag=direct status=none
    job $vol none "$V" convert "$in" --dims $d --type u16 -q --force --codec none --no-fsync -o "$W/none.vbk"
    job $vol zstd3 "$V" convert "$in" --dims $d --type u16 -q --force -o "$W/z3.vbk"
    if [ -n "${BASE:-}" ]; then
      job $vol base-none "$BASE" convert "$in" --dims $d --type u16 -q --force --codec none --no-fsync -o "$W/base-none.vbk"
      job $vol base-zstd3 "$BASE" convert "$in" --dims $d --type u16 -q --force -o "$W/base-z3.vbk"
    fi
    if [ -n "${TS_PYTHON:-}" ]; then
      IFS=, read -r nx ny nz <<< "$d"
      job $vol tensorstore "$TS_PYTHON" bench/tensorstore_pyramid.py "$in" "$nx" "$ny" "$nz" "$W/ts"
    fi
  done
  if [ "${BIG:-0}" = 1 ]; then
    in=$W/u8_1024.raw
    job u8_1024 dd dd if="$in" of="$W/dd.out" bs=16M iflag=direct oflag=direct status=none
    job u8_1024 none "$V" convert "$in" --dims 1024,1024,1024 --type u8 -q --force --codec none --no-fsync -o "$W/none8.vbk"
    job u8_1024 zstd3 "$V" convert "$in" --dims 1024,1024,1024 --type u8 -q --force -o "$W/z38.vbk"
    if [ -n "${BASE:-}" ]; then
      job u8_1024 base-none "$BASE" convert "$in" --dims 1024,1024,1024 --type u8 -q --force --codec none --no-fsync -o "$W/base-none8.vbk"
      job u8_1024 base-zstd3 "$BASE" convert "$in" --dims 1024,1024,1024 --type u8 -q --force -o "$W/base-z38.vbk"
    fi
  fi
done
rm -f "$W/dd.out"
ls -l "$W"/*.vbk
python3 bench/floor_summary.py "$OUT"
