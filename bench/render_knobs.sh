#!/usr/bin/env bash
# Accuracy against time for the renderer's knobs (sampling rate, level of detail), measured with
# volbrick's own `compare` against a reference rendered at 8 samples per voxel on level 0.
# usage: bench/render_knobs.sh [WORKDIR]    (not run in CI)
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-/tmp/vbk-render-knobs}
mkdir -p "$W"
cargo build --release --quiet
cargo build --release --quiet --example gen_ct
V=$PWD/target/release/volbrick
[ -f "$W/ct.raw" ] || target/release/examples/gen_ct "$W/ct.raw" 256 256 256
[ -f "$W/ct.vbk" ] || "$V" convert "$W/ct.raw" --dims 256,256,256 --type u16 -q --no-fsync -o "$W/ct.vbk"
R() { # name, then render flags; prints seconds
  local s e
  s=$(date +%s.%N)
  "$V" render "$W/ct.vbk" -o "$W/$1.exr" --force --size 384x384 --mode dvr "${@:2}" 2> /dev/null
  e=$(date +%s.%N)
  echo "$e - $s" | bc
}
R ref --sampling-rate 8 --lod 0 > /dev/null
printf '%-22s %8s %12s %10s\n' setting seconds rmse max_abs
for sr in 0.25 0.5 1 2 4; do
  t=$(R "sr$sr" --sampling-rate "$sr" --lod 0)
  m=$("$V" compare "$W/ref.exr" "$W/sr$sr.exr" --json --max-rmse 1 --max-abs 10 | python3 -c 'import json,sys; j=json.load(sys.stdin)["metrics"]; print(j["rmse"]["value"], j["max-abs"]["value"])')
  printf '%-22s %8.3f %12s %10s\n' "sampling-rate $sr" "$t" $m
done
for l in 0 1 2; do
  t=$(R "lod$l" --sampling-rate 1 --lod "$l")
  m=$("$V" compare "$W/ref.exr" "$W/lod$l.exr" --json --max-rmse 1 --max-abs 10 | python3 -c 'import json,sys; j=json.load(sys.stdin)["metrics"]; print(j["rmse"]["value"], j["max-abs"]["value"])')
  printf '%-22s %8.3f %12s %10s\n' "lod $l (rate 1)" "$t" $m
done
