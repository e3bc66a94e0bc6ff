#!/usr/bin/env bash
# OME-Zarr export throughput (docs/performance.md, "OME-Zarr export"): `volbrick extract` to
# OME-Zarr (NGFF 0.4 and 0.5, every level) against `extract --level 0` to NRRD from the same
# container, and against TensorStore writing the same chunks from memory
# (bench/tensorstore_ngff.py). Interleaved ROUNDS times; medians and ratios to the NRRD baseline.
# volbrick fsyncs what it writes and TensorStore does not: give a tmpfs WORKDIR (/dev/shm/…),
# where fsync costs nothing, to compare the work itself.
# Volume: 256³ u16 ellipsoid with noise (the one docs/performance.md describes), 64³ bricks.
#
#   bench/zarr_export_bench.sh WORKDIR TS_PYTHON [ROUNDS]   (VOLBRICK: default target/release/volbrick;
#                                                           TS_PYTHON: python with tensorstore, numpy)
set -euo pipefail
W=${1:?workdir}; PY=${2:?python with tensorstore and numpy}; R=${3:-5}
B=${VOLBRICK:-$(pwd)/target/release/volbrick}
mkdir -p "$W"
if [ ! -f "$W/ct256.raw" ]; then
  "$PY" - "$W/ct256.raw" <<'PY'
import sys, numpy as np
n = 256
z, y, x = np.meshgrid(*[np.linspace(-1, 1, n)] * 3, indexing="ij")
r = x * x / 0.8 + y * y / 0.6 + z * z / 0.9
v = np.where(r < 1, 1000 + 300 * (r < 0.2), 0) + np.random.default_rng(1).integers(0, 40, (n,) * 3)
v.astype("<u2").tofile(sys.argv[1])
PY
fi
[ -f "$W/ct256.vbk" ] || "$B" convert "$W/ct256.raw" --dims 256,256,256 --type u16 -o "$W/ct256.vbk" --quiet
ms() { local t0 t1; t0=$(date +%s%N); "$@" >/dev/null 2>&1; t1=$(date +%s%N); echo $(( (t1 - t0) / 1000000 )); }
declare -A T
for _ in $(seq "$R"); do
  rm -rf "$W/o.nrrd" "$W/o4.ome.zarr" "$W/o5.ome.zarr"
  T[nrrd]+="$(ms "$B" extract "$W/ct256.vbk" --level 0 -o "$W/o.nrrd") "
  T[ngff04]+="$(ms "$B" extract "$W/ct256.vbk" -o "$W/o4.ome.zarr") "
  T[ngff05]+="$(ms "$B" extract "$W/ct256.vbk" -o "$W/o5.ome.zarr" --ngff 0.5) "
  T[ts04]+="$("$PY" bench/tensorstore_ngff.py "$W/o4.ome.zarr" "$W/ts4" 0.4 | "$PY" -c 'import json,sys; print(round(1000*json.load(sys.stdin)["seconds"]))') "
  T[ts05]+="$("$PY" bench/tensorstore_ngff.py "$W/o5.ome.zarr" "$W/ts5" 0.5 | "$PY" -c 'import json,sys; print(round(1000*json.load(sys.stdin)["seconds"]))') "
done
med() { tr ' ' '\n' | grep . | sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
base=$(echo "${T[nrrd]}" | med)
printf '%-44s %8s %8s\n' "command ($R interleaved rounds)" "median" "×nrrd"
for k in nrrd ngff04 ngff05 ts04 ts05; do
  m=$(echo "${T[$k]}" | med)
  case $k in
    nrrd) label="volbrick extract --level 0 -o o.nrrd";;
    ngff04) label="volbrick extract -o o.ome.zarr (0.4)";;
    ngff05) label="volbrick extract -o o.ome.zarr --ngff 0.5";;
    ts04) label="tensorstore, same chunks, zarr v2 (write)";;
    ts05) label="tensorstore, same chunks, zarr v3 (write)";;
  esac
  printf '%-44s %6s ms %8s\n' "$label" "$m" "$(awk -v a="$m" -v b="$base" 'BEGIN {printf "%.2f", a / b}')"
done
echo "store sizes: $(du -sb "$W/o4.ome.zarr" | cut -f1) B (volbrick 0.4), $(du -sb "$W/ts4" | cut -f1) B (tensorstore v2)"
