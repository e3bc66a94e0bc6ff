#!/usr/bin/env bash
# Speed/size trade-offs of the conversion knobs (codec level, brick size, filter) on a 256³ u16
# CT-like volume, for docs/performance.md. Not run in CI.
# usage: bench/knobs.sh [WORKDIR]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-/tmp/vbk-knobs}
mkdir -p "$W"
cargo build --release --quiet
cargo build --release --quiet --example gen_ct
V=$PWD/target/release/volbrick
[ -f "$W/ct256.raw" ] || target/release/examples/gen_ct "$W/ct256.raw" 256 256 256
cat "$W/ct256.raw" > /dev/null
run() {
  local s e
  s=$(date +%s.%N)
  "$V" convert "$W/ct256.raw" --dims 256,256,256 --type u16 -q --force --no-fsync -o "$W/k.vbk" "$@"
  e=$(date +%s.%N)
  printf '%-28s %6.3f s  %10d bytes\n' "$*" "$(echo "$e - $s" | bc)" "$(stat -c %s "$W/k.vbk")"
}
echo "input: $(stat -c %s "$W/ct256.raw") bytes"
for c in none zstd:1 zstd:3 zstd:9 zstd:19; do run --codec "$c"; done
for c in zstd:1 zstd:3 zstd:9; do run --codec "$c" --no-shuffle; done
for b in 16 32 64 128 256; do run --brick-size "$b"; done
for f in mean nearest min max mode; do run --filter "$f"; done
