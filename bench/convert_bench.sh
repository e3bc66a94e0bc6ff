#!/usr/bin/env bash
# Conversion benchmarks for docs/performance.md (not run in CI).
# usage: bench/convert_bench.sh [WORKDIR]   (default /tmp/vbk-bench; needs ~4 GiB free)
# Optional peer: a Python with tensorstore and numpy in $TS_PYTHON (pip install tensorstore numpy).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-/tmp/vbk-bench}
mkdir -p "$W"
cargo build --release --quiet
cargo build --release --quiet --example gen_ct
V=$PWD/target/release/volbrick
G=$PWD/target/release/examples/gen_ct
[ -f "$W/ct512.raw" ] || "$G" "$W/ct512.raw" 512 512 512
[ -f "$W/ct2048.raw" ] || "$G" "$W/ct2048.raw" 512 512 2048
cat "$W/ct512.raw" > /dev/null
t() { local s e; s=$(date +%s.%N); "$@" > /dev/null; e=$(date +%s.%N); echo "$e - $s" | bc; }
conv() { "$V" convert "$W/ct512.raw" --dims 512,512,512 --type u16 -q --force "$@"; }
# A write floor: the same number of bytes as the --codec none output, written with 16 MiB
# write() calls by dd (no copy_file_range shortcut, unlike cp and cat).
[ -f "$W/none.vbk" ] || conv --codec none --no-fsync -o "$W/none.vbk"
OUTMB=$(( $(stat -c %s "$W/none.vbk") / 16777216 + 1 ))
# Memory-only pair: cp and convert both writing to tmpfs (no device, no dirty-page throttling).
SHM=${SHM:-/dev/shm}
echo "round cp cat dd-same-bytes dd-direct-same-bytes none none+fsync zstd3 tensorstore cp-tmpfs none-tmpfs dd-copy dd-copy-direct (seconds)"
for r in 1 2 3; do
  a=$(t cp "$W/ct512.raw" "$W/cp.raw"); rm -f "$W/cp.raw"
  b=$(t sh -c "cat '$W/ct512.raw' > '$W/cat.raw'"); rm -f "$W/cat.raw"
  g=$(t dd if=/dev/zero of="$W/dd.out" bs=16M count=$OUTMB status=none); rm -f "$W/dd.out"
  h=$(t dd if=/dev/zero of="$W/dd.out" bs=16M count=$OUTMB oflag=direct status=none); rm -f "$W/dd.out"
  i=-; j=-
  if [ -d "$SHM" ]; then
    i=$(t cp "$W/ct512.raw" "$SHM/vbk-cp.raw"); rm -f "$SHM/vbk-cp.raw"
    j=$(t conv --codec none --no-fsync -o "$SHM/vbk-none.vbk"); rm -f "$SHM/vbk-none.vbk"
  fi
  # A copy through user space (read + write of 16 MiB blocks), buffered and O_DIRECT output.
  k=$(t dd if="$W/ct512.raw" of="$W/ddc.raw" bs=16M status=none); rm -f "$W/ddc.raw"
  l=$(t dd if="$W/ct512.raw" of="$W/ddc.raw" bs=16M oflag=direct status=none); rm -f "$W/ddc.raw"
  c=$(t conv --codec none --no-fsync -o "$W/none.vbk")
  d=$(t conv --codec none -o "$W/fsync.vbk")
  e=$(t conv --codec zstd:3 --no-fsync -o "$W/z3.vbk")
  f=-
  if [ -n "${TS_PYTHON:-}" ]; then
    f=$(t "$TS_PYTHON" bench/tensorstore_pyramid.py "$W/ct512.raw" 512 512 512 "$W/ts")
  fi
  echo "$r $a $b $g $h $c $d $e $f $i $j $k $l"
done
ls -l "$W/none.vbk" "$W/z3.vbk" "$W/ct512.raw"
[ -d "$W/ts" ] && du -sb "$W/ts"
echo "CPU seconds (user system) of convert --codec none and zstd:3"
/usr/bin/time -f "none %U %S" "$V" convert "$W/ct512.raw" --dims 512,512,512 --type u16 -q --force --no-fsync --codec none -o "$W/a.vbk"
/usr/bin/time -f "zstd:3 %U %S" "$V" convert "$W/ct512.raw" --dims 512,512,512 --type u16 -q --force --no-fsync -o "$W/a.vbk"
/usr/bin/time -f "zstd:3 --no-shuffle %U %S" "$V" convert "$W/ct512.raw" --dims 512,512,512 --type u16 -q --force --no-fsync --no-shuffle -o "$W/a.vbk"
echo "peak RSS (KiB): 512^3 and 512x512x2048, default brick size, zstd:3"
/usr/bin/time -f "512^3 %M" "$V" convert "$W/ct512.raw" --dims 512,512,512 --type u16 -q --force --no-fsync -o "$W/a.vbk"
/usr/bin/time -f "512x512x2048 %M" "$V" convert "$W/ct2048.raw" --dims 512,512,2048 --type u16 -q --force --no-fsync -o "$W/b.vbk"
if command -v strace > /dev/null; then
  strace -f -e trace=pread64,pwrite64 -o "$W/trace.txt" "$V" convert "$W/ct512.raw" --dims 512,512,512 --type u16 -q --force --no-fsync --codec none -o "$W/c.vbk"
  python3 bench/iostats.py "$W/trace.txt"
fi
