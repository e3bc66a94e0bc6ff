#!/usr/bin/env bash
# Where the time of an S3 convert goes on one machine: wall, user and system seconds and peak
# RSS of `convert` (512³ u16, zstd:3) local → local, S3 → S3, local → S3 and S3 → local, and
# the CPU seconds the S3 server spent during each (from /proc/PID/stat), interleaved ROUNDS
# times; also a plain boto3 upload of the output (16 MiB parts, 2 at once). Not run in CI.
# SERVER=seaweedfs (default; tests/s3/run.sh starts it) or SERVER=s3s-fs (s3s-fs 0.14.1 from
# crates.io, `cargo install`ed into target/s3s-fs on first use, data under WORKDIR).
# usage: bench/s3_cpu_bench.sh [WORKDIR] [ROUNDS]     (default /tmp/vbk-s3-cpu, 3)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" != "--inner" ]; then
    W=${1:-/tmp/vbk-s3-cpu}
    ROUNDS=${2:-3}
    mkdir -p "$W"
    cargo build --release --quiet --bin volbrick --example gen_ct
    [ -f "$W/ct512.raw" ] || target/release/examples/gen_ct "$W/ct512.raw" 512 512 512
    BOTO=$PWD/target/s3-bench-venv
    if [ ! -x "$BOTO/bin/python" ] || ! "$BOTO/bin/python" -c 'import boto3' 2>/dev/null; then
        python3 -m venv "$BOTO" && "$BOTO/bin/pip" install -q boto3
    fi
    export BOTO
    case ${SERVER:-seaweedfs} in
    seaweedfs)
        exec bash tests/s3/run.sh --exec bash bench/s3_cpu_bench.sh --inner "$W" "$ROUNDS" ;;
    s3s-fs)
        S3S=$PWD/target/s3s-fs
        if [ ! -x "$S3S/bin/s3s-fs" ]; then
            cargo install --locked --root "$S3S" s3s-fs@0.14.1 --features binary \
                || { echo "s3_cpu_bench.sh: cargo install s3s-fs failed" >&2; exit 1; }
        fi
        D=$W/s3s-data
        rm -rf "$D" && mkdir -p "$D/volbrick-test"
        PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
        export AWS_ACCESS_KEY_ID=bench-key AWS_SECRET_ACCESS_KEY=bench-secret-$RANDOM$RANDOM
        export AWS_REGION=us-east-1 AWS_ENDPOINT_URL=http://127.0.0.1:$PORT AWS_ALLOW_HTTP=true
        export VOLBRICK_S3_TEST_BUCKET=volbrick-test
        "$S3S/bin/s3s-fs" --host 127.0.0.1 --port "$PORT" --access-key "$AWS_ACCESS_KEY_ID" \
            --secret-key "$AWS_SECRET_ACCESS_KEY" "$D" > "$W/s3s-fs.log" 2>&1 &
        SERVER_PID=$!
        trap 'kill $SERVER_PID' EXIT
        sleep 1
        export SERVER_PID
        bash bench/s3_cpu_bench.sh --inner "$W" "$ROUNDS"
        exit $? ;;
    *) echo "s3_cpu_bench.sh: SERVER is seaweedfs or s3s-fs" >&2; exit 2 ;;
    esac
fi
W=$2
ROUNDS=$3
V=$PWD/target/release/volbrick
P=${SERVER_PID:-$(pgrep -n -f "weed mini")}
B=s3://$VOLBRICK_S3_TEST_BUCKET/cpu-$$
cpu() { awk '{print $14 + $15}' "/proc/$P/stat"; }
"$BOTO/bin/python" - "$W/ct512.raw" "$VOLBRICK_S3_TEST_BUCKET" "cpu-$$/ct512.raw" <<'PY'
import sys, boto3
boto3.client("s3").upload_file(sys.argv[1], sys.argv[2], sys.argv[3])
PY
cat "$W/ct512.raw" > /dev/null
echo "round job wall_s user_s sys_s peak_rss_kib server_cpu_s"
for r in $(seq "$ROUNDS"); do
    for job in local s3-s3 local-s3 s3-local; do
        case $job in
        local) i=$W/ct512.raw o=$W/out.vbk ;;
        s3-s3) i=$B/ct512.raw o=$B/s3s3.vbk ;;
        local-s3) i=$W/ct512.raw o=$B/locals3.vbk ;;
        s3-local) i=$B/ct512.raw o=$W/s3local.vbk ;;
        esac
        c0=$(cpu)
        /usr/bin/time -f "%e %U %S %M" -o "$W/time.txt" "$V" convert "$i" --dims 512,512,512 \
            --type u16 -q --force -o "$o"
        c1=$(cpu)
        echo "$r $job $(cat "$W/time.txt") $(python3 -c "print(($c1 - $c0) / 100)")"
    done
    c0=$(cpu)
    t=$("$BOTO/bin/python" - "$W/out.vbk" "$VOLBRICK_S3_TEST_BUCKET" "cpu-$$/boto3.bin" <<'PY'
import sys, time, boto3
from boto3.s3.transfer import TransferConfig
c = TransferConfig(multipart_chunksize=16 << 20, multipart_threshold=16 << 20, max_concurrency=2)
t = time.time()
boto3.client("s3").upload_file(sys.argv[1], sys.argv[2], sys.argv[3], Config=c)
print(f"{time.time() - t:.2f}")
PY
)
    c1=$(cpu)
    echo "$r boto3-upload $t 0 0 0 $(python3 -c "print(($c1 - $c0) / 100)")"
done | tee "$W/cpu.txt"
python3 - "$W/cpu.txt" <<'PY'
import sys, statistics as st, collections
rows = collections.defaultdict(list)
for l in open(sys.argv[1]).read().split("\n")[1:]:
    f = l.split()
    if len(f) == 7:
        rows[f[1]].append(list(map(float, f[2:])))
med = {k: [st.median(r[i] for r in v) for i in range(5)] for k, v in rows.items()}
base = med["local"][0]
print("medians: job wall (× local) client CPU-s server CPU-s peak RSS (× local)")
for k, (w, u, s, m, c) in med.items():
    rss = f"{m / 1024:.0f} MiB ({m / med['local'][3]:.2f}×)" if m else "-"
    print(f"  {k:12} {w:5.2f} s ({w / base:4.2f}×)  {u + s:5.2f}  {c:5.2f}  {rss}")
PY
