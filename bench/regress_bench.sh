#!/usr/bin/env bash
# `volbrick regress` wall time for a 20-case suite against the same renders and comparisons as a
# serial shell loop of `volbrick render` + `volbrick compare`, and the size of the reports.
# usage: bench/regress_bench.sh [WORKDIR] [SIZE]   (from the repository root, after
#        cargo build --release; SIZE of each image, default 256x256)
# Both sides read the same container (converted once, not timed); goldens come from a first
# `regress --bless` (not timed). Each timing is the best of 3.
set -euo pipefail
W=${1:-/tmp/volbrick-regress-bench}
SIZE=${2:-256x256}
B=$(pwd)/target/release/volbrick
rm -rf "$W"
mkdir -p "$W/goldens" "$W/loop"
"$B" convert fixtures/sample/ct_phantom.nrrd -o "$W/ct.vbk" --quiet --no-fsync
modes=(dvr tf2d iso clearview mip slice dvr dvr iso mip)
{
  echo 'name = "bench20"'
  echo '[defaults]'
  echo 'checks = { max-rmse = 0.0 }'
  for i in $(seq 0 19); do
    m=${modes[$((i % 10))]}
    az=$((i * 17))
    echo "[[case]]"
    echo "name = \"c$i-$m\""
    echo "input = \"ct.vbk\""
    echo "args = [\"--mode\", \"$m\", \"--size\", \"$SIZE\", \"--azimuth\", \"$az\"]"
    echo "golden = \"goldens/c$i-$m.png\""
  done
} > "$W/suite.toml"
"$B" regress "$W/suite.toml" --bless --quiet --out "$W/out" > /dev/null
best() { sort -n | head -1; }
t_regress=$(for r in 1 2 3; do
  s=$(date +%s.%N)
  "$B" regress "$W/suite.toml" --out "$W/out" --junit "$W/junit.xml" --html "$W/report.html" \
    --markdown "$W/summary.md" --quiet > /dev/null
  e=$(date +%s.%N)
  echo "$e - $s" | bc
done | best)
t_loop=$(for r in 1 2 3; do
  s=$(date +%s.%N)
  for i in $(seq 0 19); do
    m=${modes[$((i % 10))]}
    az=$((i * 17))
    "$B" render "$W/ct.vbk" -o "$W/loop/c$i.png" --mode "$m" --size "$SIZE" --azimuth "$az" \
      --force --quiet
    "$B" compare "$W/goldens/c$i-$m.png" "$W/loop/c$i.png" --max-rmse 0 > /dev/null
  done
  e=$(date +%s.%N)
  echo "$e - $s" | bc
done | best)
echo "cores=$(nproc) cases=20 size=$SIZE"
echo "regress (parallel cases, reports written): ${t_regress} s"
echo "serial render+compare loop:               ${t_loop} s"
echo "ratio loop/regress: $(echo "scale=2; $t_loop / $t_regress" | bc)"
echo "report sizes: html=$(stat -c %s "$W/report.html") B junit=$(stat -c %s "$W/junit.xml") B markdown=$(stat -c %s "$W/summary.md") B"
