#!/usr/bin/env bash
# The object-storage targets other than convert and render (docs/object-storage.md,
# docs/performance.md), in one run on one local S3 server (SeaweedFS, started by
# tests/s3/run.sh), ROUNDS rounds alternating each pair, medians and ratios:
#  (a) `verify s3://…/big.vbk` of a ~1 GB container (1024×1024×448 u16, --codec none, so
#      that the container is ~1 GB) against a plain parallel download of the same object
#      (16 MiB ranged GETs, 8 at once, into memory: the volbrick-s3 example `objects get`);
#  (b) `extract ct512.vbk -o s3://…/x.ome.zarr --ngff 0.5` (sharded, the default shard size)
#      against the same export to a local folder, and the objects the S3 store holds (all, and
#      under level 0's `0/`) against 1 per 64 MiB of level-0 voxels;
#  (c) with OLD=PATH_TO_AN_OLDER_VOLBRICK, the read-ahead of sequential scans: `convert` of the
#      raw object s3://…/ct512.raw (512³ u16, 256 MiB) to a local container, and `verify` of
#      big.vbk, by that binary and by this one.
# EXPORT_FLAGS (e.g. "--shard-bytes 64M") are added to both exports of (b).
# PARTS=abc (default) picks the parts to run ((c) needs OLD too). Prints the load average
# before and after. Not run in CI.
# usage: bench/s3_targets_bench.sh [WORKDIR] [ROUNDS]   (default /tmp/vbk-s3-targets, 3)
#   PROFILE=test builds and times the test profile (opt-level 2, target/debug) instead of
#   release
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" != "--inner" ]; then
    W=${1:-/tmp/vbk-s3-targets}
    ROUNDS=${2:-3}
    mkdir -p "$W"
    PROFILE=${PROFILE:-release}
    DIR=target/$([ "$PROFILE" = release ] && echo release || echo debug)
    cargo build --profile "$PROFILE" --quiet --bin volbrick --example gen_ct
    cargo build --profile "$PROFILE" --quiet -p volbrick-s3 --example objects
    VOLBRICK=$PWD/$DIR/volbrick
    OBJECTS=$PWD/$DIR/examples/objects
    [ -f "$W/ct512.raw" ] || "$DIR/examples/gen_ct" "$W/ct512.raw" 512 512 512
    [ -f "$W/big.raw" ] || "$DIR/examples/gen_ct" "$W/big.raw" 1024 1024 448
    [ -f "$W/ct512.vbk" ] || "$VOLBRICK" convert "$W/ct512.raw" --dims 512,512,512 --type u16 \
        -q -o "$W/ct512.vbk"
    [ -f "$W/big.vbk" ] || "$VOLBRICK" convert "$W/big.raw" --dims 1024,1024,448 --type u16 \
        --codec none -q -o "$W/big.vbk"
    export VOLBRICK OBJECTS OLD=${OLD:-} PARTS=${PARTS:-abc} EXPORT_FLAGS=${EXPORT_FLAGS:-}
    exec bash tests/s3/run.sh --exec bash bench/s3_targets_bench.sh --inner "$W" "$ROUNDS"
fi
W=$2
ROUNDS=$3
V=$VOLBRICK
B=s3://$VOLBRICK_S3_TEST_BUCKET/targets-$$
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
if [[ $PARTS == *a* || $PARTS == *c* ]]; then
    "$OBJECTS" put "$W/big.vbk" "$B/big.vbk"
    "$OBJECTS" put "$W/ct512.raw" "$B/ct512.raw"
fi
ls -l "$W/big.vbk" "$W/ct512.vbk"
# seconds of one command (its output dropped)
t() {
    /usr/bin/time -f "%e" -o "$W/t.txt" "$@" > /dev/null
    cat "$W/t.txt"
}
rm -f "$W/a.txt" "$W/b.txt" "$W/c.txt"
[[ $PARTS == *a* ]] && echo "(a) round  verify s3 (s)  parallel GET (s)"
for r in $(seq "$ROUNDS"); do
    [[ $PARTS == *a* ]] || break
    v=$(t "$V" verify "$B/big.vbk")
    g=$("$OBJECTS" get "$B/big.vbk" | cut -d' ' -f1)
    echo "$r $v $g" | tee -a "$W/a.txt"
done
[[ $PARTS == *b* ]] && echo "(b) round  export local (s)  export s3 (s)"
for r in $(seq "$ROUNDS"); do
    [[ $PARTS == *b* ]] || break
    rm -rf "$W/x.ome.zarr"
    l=$(t "$V" extract "$W/ct512.vbk" -o "$W/x.ome.zarr" --ngff 0.5 -q $EXPORT_FLAGS)
    s=$(t "$V" extract "$W/ct512.vbk" -o "$B/x$r.ome.zarr" --ngff 0.5 -q $EXPORT_FLAGS)
    echo "$r $l $s" | tee -a "$W/b.txt"
done
level0=0
if [[ $PARTS == *b* ]]; then
    read -r objs bytes level0 <<<"$("$OBJECTS" count "$B/x1.ome.zarr/" "0/")"
    echo "(b) s3 store: $objs objects, $bytes bytes, $level0 under 0/ (its zarr.json and the shards; local: $(find "$W/x.ome.zarr" -type f | wc -l) files)"
fi
if [ -n "$OLD" ] && [[ $PARTS == *c* ]]; then
    echo "(c) round  convert s3 raw: old new (s)  verify s3: old new (s)"
    for r in $(seq "$ROUNDS"); do
        co=$(t "$OLD" convert "$B/ct512.raw" --dims 512,512,512 --type u16 -q --force -o "$W/o.vbk")
        cn=$(t "$V" convert "$B/ct512.raw" --dims 512,512,512 --type u16 -q --force -o "$W/o.vbk")
        vo=$(t "$OLD" verify "$B/big.vbk")
        vn=$(t "$V" verify "$B/big.vbk")
        echo "$r $co $cn $vo $vn" | tee -a "$W/c.txt"
    done
fi
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
BIG=$(stat -c %s "$W/big.vbk")
python3 - "$W" "$BIG" "$level0" <<'PY'
import os, sys, statistics as st
w, big, level0 = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def rows(n):
    p = os.path.join(w, n)
    return [list(map(float, l.split()[1:])) for l in open(p).read().splitlines()] if os.path.exists(p) else []
med = lambda rs, i: st.median(r[i] for r in rs)
a = rows("a.txt")
if a:
    v, g = med(a, 0), med(a, 1)
    print(f"(a) verify s3 {big/v/1e6:.0f} MB/s ({v:.2f} s), parallel GET {big/g/1e6:.0f} MB/s ({g:.2f} s): "
          f"verify at {g/v*100:.0f} % of the download (target >= 70 %)")
b = rows("b.txt")
if b:
    l, s = med(b, 0), med(b, 1)
    bound = -(-(512 ** 3 * 2) // (64 << 20)) + 1
    print(f"(b) export local {l:.2f} s, to s3 {s:.2f} s: {s/l:.2f}x (target <= 1.5x); {level0} objects "
          f"under level 0's 0/, its zarr.json included (bound: {bound}, 1 shard per 64 MiB and the zarr.json)")
c = rows("c.txt")
if c:
    co, cn, vo, vn = (med(c, i) for i in range(4))
    print(f"(c) convert s3 raw: {co:.2f} s without read-ahead, {cn:.2f} s with ({co/cn:.2f}x); "
          f"verify s3: {vo:.2f} s before, {vn:.2f} s with the next batch in flight ({vo/vn:.2f}x)")
PY
for f in a b c; do rm -f "$W/$f.txt"; done
