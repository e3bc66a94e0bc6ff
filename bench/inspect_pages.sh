#!/usr/bin/env bash
# Size and time of the inspect pictures (--map, --histogram, --html) for the shipped sample and a
# 512³ u16 CT-like volume (64³ and 16³ bricks), against `inspect --json` timed in the same run.
# For docs/performance.md; not run in CI.
# usage: bench/inspect_pages.sh [WORKDIR]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-/tmp/vbk-inspect}
mkdir -p "$W"
cargo build --release --quiet
cargo build --release --quiet --example gen_ct
V=$PWD/target/release/volbrick
[ -f "$W/ct512.raw" ] || target/release/examples/gen_ct "$W/ct512.raw" 512 512 512
[ -f "$W/sample.vbk" ] || $V convert fixtures/sample/ct_phantom.nrrd -o "$W/sample.vbk" -q --no-fsync
[ -f "$W/ct512.vbk" ] || $V convert "$W/ct512.raw" --dims 512,512,512 --type u16 -o "$W/ct512.vbk" -q --no-fsync
[ -f "$W/ct512b16.vbk" ] || $V convert "$W/ct512.raw" --dims 512,512,512 --type u16 --brick-size 16 \
  -o "$W/ct512b16.vbk" -q --no-fsync
# best of 3 wall seconds of a command
best() {
  local b=999999
  for _ in 1 2 3; do
    local t0 t1
    t0=$(date +%s%N)
    "$@" >/dev/null
    t1=$(date +%s%N)
    local ms=$(((t1 - t0) / 1000000))
    [ "$ms" -lt "$b" ] && b=$ms
  done
  echo "$b"
}
printf "%-12s %-10s %9s %9s %12s\n" container output ms "x json" bytes
for c in sample ct512 ct512b16; do
  f="$W/$c.vbk"
  base=$(best $V inspect "$f" --json)
  printf "%-12s %-10s %9s %9s %12s\n" "$c" "--json" "$base" "1.0" "-"
  for o in map histogram html; do
    ext=png
    [ "$o" = html ] && ext=html
    out="$W/$c.$o.$ext"
    ms=$(best $V inspect "$f" --$o "$out" --force)
    printf "%-12s %-10s %9s %9.1f %12s\n" "$c" "--$o" "$ms" "$(echo "$ms / $base" | bc -l)" "$(stat -c %s "$out")"
  done
  ms=$(best $V inspect "$f" --html "$W/$c.v.html" --verify --force)
  printf "%-12s %-10s %9s %9.1f %12s\n" "$c" "--html --verify" "$ms" "$(echo "$ms / $base" | bc -l)" "$(stat -c %s "$W/$c.v.html")"
done
