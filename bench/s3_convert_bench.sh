#!/usr/bin/env bash
# convert 512³ u16 (zstd:3, the default codec) local → local against local → S3 and S3 → S3 (the
# raw input uploaded first, not timed), interleaved in one run on one local S3 server
# (SeaweedFS, started by tests/s3/run.sh): wall time and peak RSS (/usr/bin/time -f %M) of
# each, and their ratios (docs/performance.md); and, as the floor of any
# S3 output on this server, a plain upload of the same container with boto3 (installed from
# PyPI into target/s3-bench-venv; 16 MiB parts, 2 and 8 at once). Not run in CI.
# usage: bench/s3_convert_bench.sh [WORKDIR] [ROUNDS]   (default /tmp/vbk-s3-bench, 3 rounds)
#   PROFILE=test to build and time the test profile (opt-level 2, target/debug) instead of
#   release
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" != "--inner" ]; then
    W=${1:-/tmp/vbk-s3-bench}
    ROUNDS=${2:-3}
    mkdir -p "$W"
    PROFILE=${PROFILE:-release}
    DIR=target/$([ "$PROFILE" = release ] && echo release || echo debug)
    cargo build --profile "$PROFILE" --quiet --bin volbrick
    VOLBRICK=$PWD/$DIR/volbrick
    if [ ! -f "$W/ct512.raw" ]; then
        cargo build --profile "$PROFILE" --quiet --example gen_ct
        "$DIR/examples/gen_ct" "$W/ct512.raw" 512 512 512
    fi
    BOTO=$PWD/target/s3-bench-venv
    if [ ! -x "$BOTO/bin/python" ] || ! "$BOTO/bin/python" -c 'import boto3' 2>/dev/null; then
        python3 -m venv "$BOTO" && "$BOTO/bin/pip" install -q boto3
    fi
    export VOLBRICK BOTO
    exec bash tests/s3/run.sh --exec bash bench/s3_convert_bench.sh --inner "$W" "$ROUNDS"
fi
W=$2
ROUNDS=$3
V=$VOLBRICK
B=s3://$VOLBRICK_S3_TEST_BUCKET/bench-$$
cat "$W/ct512.raw" > /dev/null
# one run of INPUT: prints "SECONDS PEAK_RSS_KIB"
run_in() {
    local input=$1
    shift
    /usr/bin/time -f "%e %M" -o "$W/time.txt" "$V" convert "$input" --dims 512,512,512 \
        --type u16 -q --force "$@" > /dev/null
    tail -n 1 "$W/time.txt"
}
run() { run_in "$W/ct512.raw" "$@"; }
# a plain upload of FILE with boto3, P parts at once: prints its seconds
upload() {
    "$BOTO/bin/python" - "$1" "$2" "$VOLBRICK_S3_TEST_BUCKET" "bench-$$/floor.bin" <<'PY'
import sys, time, boto3
from boto3.s3.transfer import TransferConfig
c = TransferConfig(multipart_chunksize=16 << 20, multipart_threshold=16 << 20,
                   max_concurrency=int(sys.argv[2]))
t = time.time()
boto3.client("s3").upload_file(sys.argv[1], sys.argv[3], sys.argv[4], Config=c)
print(f"{time.time() - t:.2f}")
PY
}
# the S3 → S3 input, uploaded once (not timed)
"$BOTO/bin/python" - "$W/ct512.raw" "$VOLBRICK_S3_TEST_BUCKET" "bench-$$/ct512.raw" <<'PY'
import sys, boto3
boto3.client("s3").upload_file(sys.argv[1], sys.argv[2], sys.argv[3])
PY
rm -f "$W/rounds.txt"
echo "round  local→local (s KiB)  local→local --no-fsync  local→S3  boto3 upload 2|8 at once (s)" \
    " S3→S3  local→local again"
for r in $(seq "$ROUNDS"); do
    a=$(run -o "$W/out.vbk")
    b=$(run --no-fsync -o "$W/out.vbk")
    c=$(run -o "$B/ct512.vbk")
    d="$(upload "$W/out.vbk" 2) $(upload "$W/out.vbk" 8)"
    e=$(run_in "$B/ct512.raw" -o "$B/s3s3.vbk")
    f=$(run -o "$W/out.vbk")
    echo "$r  $a  $b  $c  $d  $e  $f" | tee -a "$W/rounds.txt"
done
ls -l "$W/out.vbk"
python3 - "$W/rounds.txt" <<'PY'
import sys, statistics as st
rows = [list(map(float, l.split()[1:])) for l in open(sys.argv[1]).read().splitlines()]
med = lambda i: st.median(r[i] for r in rows)
lt, lm, nt, nm, st_, sm, u2, u8, xt, xm, lt2, lm2 = (med(i) for i in range(12))
# local → local runs twice a round (before and after the S3 runs): its baseline is the median
# of all of them
lt = st.median([r[0] for r in rows] + [r[10] for r in rows])
lm = st.median([r[1] for r in rows] + [r[11] for r in rows])
print(f"medians: local→local {lt:.2f} s {lm/1024:.0f} MiB; --no-fsync {nt:.2f} s {nm/1024:.0f} MiB; "
      f"local→S3 {st_:.2f} s {sm/1024:.0f} MiB; boto3 upload {u2:.2f} s (2 at once), {u8:.2f} s (8)")
print(f"ratios: S3/local time {st_/lt:.2f}× (vs --no-fsync {st_/nt:.2f}×), peak RSS {sm/lm:.2f}×; "
      f"upload alone/local {min(u2, u8)/lt:.2f}×; S3 convert/upload alone {st_/min(u2, u8):.2f}×")
print(f"S3→S3: {xt:.2f} s {xm/1024:.0f} MiB: time {xt/lt:.2f}× local→local, peak RSS {xm/lm:.2f}×")
PY
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
rm -f "$W/rounds.txt"
