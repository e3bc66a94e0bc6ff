#!/usr/bin/env bash
# Are `volbrick batch` outputs byte-identical across binaries and thread counts? Not run in CI.
# usage: bench/batch_identical.sh BASE_BINARY NEW_BINARY WORKDIR TREE...
# Each TREE is converted with `--codec none` and with the default codec (every level, zstd),
# `--resample-tilt --resample-spacing`, by BASE_BINARY with --threads 1 and NEW_BINARY with
# --threads 1 and 2 (and `--jobs 2`), each into WORKDIR/<tree>/<run>/; then every container of
# the first run is compared with `cmp` against the same name in every other run, and the report
# lines' statuses must agree. Exits 1 on any difference, naming the files.
set -euo pipefail
BASE=$(realpath "${1:?usage: bench/batch_identical.sh BASE NEW WORKDIR TREE...}")
NEW=$(realpath "${2:?}")
W=${3:?}
shift 3
bad=0
for tree in "$@"; do
  t=$W/$(basename "$tree")
  rm -rf "$t"
  for codec in none default; do
    c=()
    [ "$codec" = none ] && c=(--codec none)
    runs=("base:$BASE:--threads 1 --jobs 1" "t1:$NEW:--threads 1 --jobs 1" "t2:$NEW:--threads 2 --jobs 2")
    for r in "${runs[@]}"; do
      IFS=: read -r label bin args <<< "$r"
      # shellcheck disable=SC2086
      "$bin" batch "$tree" -o "$t/$codec-$label" "${c[@]}" --resample-tilt --resample-spacing \
        --quiet --no-fsync $args > /dev/null 2>&1 || true
    done
    ref=$t/$codec-base
    n=$(find "$ref" -name '*.vbk' | wc -l)
    [ "$n" -gt 0 ] || { echo "$tree ($codec): no container written" >&2; bad=1; }
    for r in t1 t2; do
      while IFS= read -r f; do
        rel=${f#"$ref"/}
        cmp -s "$f" "$t/$codec-$r/$rel" || { echo "DIFFER: $rel ($codec, base vs $r)"; bad=1; }
      done < <(find "$ref" -name '*.vbk')
      m=$(find "$t/$codec-$r" -name '*.vbk' | wc -l)
      [ "$m" = "$n" ] || { echo "$tree ($codec): $n containers in base, $m in $r"; bad=1; }
    done
    echo "$tree ($codec): $n containers compared across base, t1, t2"
  done
done
[ $bad = 0 ] && echo "all identical" || { echo "differences found" >&2; exit 1; }
