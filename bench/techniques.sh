#!/usr/bin/env bash
# Pre-integration and adaptive steps against plain fixed-step dvr, measured with
# `volbrick tradeoff` (docs/performance.md, "Techniques that move the curve"): the three scenes
# of bench/accuracy.sh with their default TF, and the CT with a thin TF peak (a 40 HU wide
# bone shell), each against its own converged reference; prints one markdown table per run.
#
#   bench/techniques.sh [WORKDIR]     (release build: target/release/volbrick; ~10 min on 2 cores)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
work=${1:-$(mktemp -d "${TMPDIR:-/tmp}/volbrick-techniques.XXXXXX")}
mkdir -p "$work"
cd "$root"
n=${N:-160}
size=${SIZE:-384x384}
runs=${RUNS:-3}
vb=${VOLBRICK:-$root/target/release/volbrick}
[ -x "$vb" ] || cargo build --release --locked --quiet
gen_ct=${GEN_CT:-target/release/examples/gen_ct}
[ -x "$gen_ct" ] || cargo build --release --locked --quiet --example gen_ct
[ -f "$work/ct.raw" ] || "$gen_ct" "$work/ct.raw" "$n" "$n" "$n"
[ -f "$work/mr.raw" ] || python3 bench/accuracy_volumes.py mr "$n" "$work/mr.raw"
[ -f "$work/thin.raw" ] || python3 bench/accuracy_volumes.py thin "$n" "$work/thin.raw"
for s in ct:u16 mr:u16 thin:u8; do
  [ -f "$work/${s%%:*}.vbk" ] || "$vb" convert "$work/${s%%:*}.raw" --dims "$n,$n,$n" \
    --type "${s##*:}" -o "$work/${s%%:*}.vbk" --quiet
done
peak=(--tf-point -1000:1,1,1:0 --tf-point 280:1,0.9,0.8:0 --tf-point 300:1,0.9,0.8:0.8
      --tf-point 320:1,0.9,0.8:0 --tf-point 3000:1,1,1:0)
run() { # NAME TF-FLAGS… -- KNOBS…
  local name=$1; shift
  "$vb" tradeoff "$work/${name%%-*}.vbk" "$@" --runs "$runs" --json --threads 2 --force \
    --work "$work/$name-work" --quiet --size "$size" --shading off >"$work/$name.json"
  python3 - "$work/$name.json" "$name" <<'PY'
import json, sys
t = json.load(open(sys.argv[1])); r = t["reference"]
rows = t["rows"]; names = list(rows[-1]["knobs"].keys())
print(f"\n{sys.argv[2]}: reference rate {r['sampling_rate']:g} ({'converged' if r['converged'] else 'NOT converged'})\n")
print("| " + " | ".join(names) + " | frame ms | process ms | rmse | front |")
print("|" + "---|" * len(names) + "---:|---:|---:|---|")
for x in rows:
    k = ["(default)"] + [""] * (len(names) - 1) if x["default"] else [str(x["knobs"][n]) for n in names]
    print("| " + " | ".join(k) + f" | {x['frame_ms']:.1f} | {x['process_ms']:.1f} | {x['rmse']:.2e} | {'*' if x['pareto'] else ''} |")
PY
}
for s in ct mr thin; do
  run "$s" --knob sampling-rate=0.25,0.5,1 --knob preintegrate=off,on
  run "$s-adaptive" --knob sampling-rate=0.5,1 --knob adaptive-step=0,0.01,0.05
done
run ct-peak "${peak[@]}" --knob sampling-rate=0.25,0.5,1,2 --knob preintegrate=off,on
cut -d' ' -f1-3 /proc/loadavg | sed 's/^/load average: /'
