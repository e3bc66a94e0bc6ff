#!/usr/bin/env bash
# Convert and render times of two volbrick binaries, interleaved (old, new, old, new, …) on the
# same inputs in one run, so that the machine's load hits both alike. Prints each median and the
# ratio new/old (below 1: new is faster).
#
#   bench/old_vs_new.sh OLD_BINARY NEW_BINARY WORK_DIR [ROUNDS]   (ROUNDS default 5)
#
# Volume: 256³ u16 CT-like (an ellipsoid with a shell and a bone-like cylinder, ±20 noise),
# 32 MiB, written once into WORK_DIR. Convert: `convert … --no-fsync -q`; render: dvr, iso,
# mip and tf2d at 1024x1024 from the container each binary wrote.
set -euo pipefail
old=${1:?usage: bench/old_vs_new.sh OLD NEW WORK_DIR [ROUNDS]}
new=${2:?usage: bench/old_vs_new.sh OLD NEW WORK_DIR [ROUNDS]}
work=${3:?usage: bench/old_vs_new.sh OLD NEW WORK_DIR [ROUNDS]}
rounds=${4:-5}
mkdir -p "$work"
vol="$work/ct256.raw"
if [ ! -s "$vol" ]; then
  python3 - "$vol" <<'PY'
import random, struct, sys
n = 256
rng = random.Random(1)
noise = [rng.randrange(0, 41) for _ in range(4096)]
with open(sys.argv[1], "wb") as f:
    for z in range(n):
        dz = (z - 127.5) / n
        for y in range(n):
            dy = (y - 127.5) / n
            row = []
            for x in range(n):
                dx = (x - 127.5) / n
                e = (dx / 0.42) ** 2 + (dy / 0.32) ** 2 + (dz / 0.45) ** 2
                v = 0
                if e < 1:
                    v = 1040 if e < 0.9 else 1010
                    r2 = dx * dx + (dy - 0.12) ** 2
                    if 0.0036 < r2 < 0.01 and abs(dz) < 0.4:
                        v = 1900
                row.append(v + noise[(x * 7 + y * 13 + z * 29) % 4096])
            f.write(struct.pack(f"<{n}H", *row))
PY
fi
now() { date +%s.%N; }
declare -A t
for ((r = 0; r < rounds; r++)); do
  for who in old new; do
    bin=${!who}
    s=$(now)
    "$bin" convert "$vol" --dims 256,256,256 --type u16 --no-fsync --force -q -o "$work/$who.vbk"
    t[convert,$who]+="$(echo "$(now) - $s" | bc) "
  done
  for mode in dvr iso mip tf2d; do
    for who in old new; do
      bin=${!who}
      s=$(now)
      "$bin" render "$work/$who.vbk" -o "$work/$who-$mode.png" --mode "$mode" --size 1024x1024 \
        --force --quiet
      t[$mode,$who]+="$(echo "$(now) - $s" | bc) "
    done
  done
done
for job in convert dvr iso mip tf2d; do
  python3 - "$job" "${t[$job,old]}" "${t[$job,new]}" <<'PY'
import statistics, sys
job, old, new = sys.argv[1], [float(x) for x in sys.argv[2].split()], [float(x) for x in sys.argv[3].split()]
mo, mn = statistics.median(old), statistics.median(new)
print(f"{job:8} old {mo:7.3f} s  new {mn:7.3f} s  new/old {mn / mo:5.3f}  ({len(old)} rounds each)")
PY
done
