#!/usr/bin/env bash
# The issue-13 targets against VTK's vtkFixedPointVolumeRayCastMapper, in one interleaved run
# (docs/performance.md, "Against VTK at equal error"): 256³ u8 phantom, 512², 1D TF, unshaded,
# the same camera and TF in both, 2 threads. Each renderer's error is its RMSE (8-bit sRGB R, G, B
# of the PNGs) against its own 16× supersampled image. volbrick's candidates: sampling rates
# 1 … 1/16 at levels 0, 1 and 2, plain and pre-integrated; the cheapest whose RMSE is at most
# VTK's is "equal error". The container has the converter's default bricks (64³; BRICK=N for
# others). Frame times: median of turntable frames 2–5 (bricks cached); process: wall
# time of one whole single-frame `volbrick render` (what a CI render costs).
#
#   bench/vtk_targets.sh WORKDIR VTK_PYTHON     (release build; VTK_PYTHON: python with vtk, numpy)
set -euo pipefail
W=${1:?workdir}; PY=${2:?python with vtk}
B=${VOLBRICK:-$(pwd)/target/release/volbrick}
mkdir -p "$W"
[ -f "$W/u8_256.raw" ] || python3 bench/phantom.py 256 "$W/u8_256.raw" u8
BRICK=${BRICK:-}
V="$W/u8${BRICK:+_b$BRICK}.vbk"
# shellcheck disable=SC2086
[ -f "$V" ] || "$B" convert "$W/u8_256.raw" -o "$V" --dims 256,256,256 --type u8 ${BRICK:+--brick-size $BRICK} --quiet --no-fsync
TF="--tf-point 25.5:0.5,0.1,0.05:0 --tf-point 102:0.9,0.5,0.2:0.08 --tf-point 178.5:1,0.85,0.6:0.3 --tf-point 255:1,1,1:0.6"
COMMON="--size 512x512 --shading off --threads 2 --distance 768 --fov 30 $TF --force --quiet"
vtkrun() { env -u DISPLAY VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow "$PY" bench/vtk_fixedpoint.py "$W/u8_256.raw" 256 512 2 0 "$@"; }
rmse8() { "$PY" - "$1" "$2" <<'PY'
import sys, numpy as np, vtk
from vtk.util.numpy_support import vtk_to_numpy
def rd(p):
    r = vtk.vtkPNGReader(); r.SetFileName(p); r.Update(); i = r.GetOutput(); w, h, _ = i.GetDimensions()
    return vtk_to_numpy(i.GetPointData().GetScalars()).reshape(h, w, -1)[:, :, :3].astype(np.float64)
a, b = rd(sys.argv[1]), rd(sys.argv[2]); print(f"{np.sqrt(np.mean((a - b) ** 2)):.3f}")
PY
}
vbframe() { # median ms of turntable frames 2-9
  # shellcheck disable=SC2086
  "$B" render "$V" -o "$W/turn.png" --frames 9 $COMMON --stats "$@" 2>&1 \
    | grep -o " ms=[0-9]*" | tail -8 | cut -d= -f2 | sort -n | sed -n 4p
}
vbproc() { # wall ms of one whole render process
  local t0 t1; t0=$(date +%s%N)
  # shellcheck disable=SC2086
  "$B" render "$V" -o "$W/proc.png" $COMMON "$@"; t1=$(date +%s%N)
  echo $(( (t1 - t0) / 1000000 ))
}
# references and the error of every candidate (deterministic: measured once)
vtkrun 1 "$W/vtk_sd16.png" 0.0625 >/dev/null
vtkrun 1 "$W/vtk_sd1.png" 1 >/dev/null
# shellcheck disable=SC2086
"$B" render "$V" -o "$W/vb_ref.png" --lod 0 --sampling-rate 16 $COMMON
vtk_err=$(rmse8 "$W/vtk_sd1.png" "$W/vtk_sd16.png")
echo "vtk sample distance 1: rmse8 vs own 16x = $vtk_err"
cands=()
for lod in 0 1 2; do
  for pre in off on; do
    for r in 1 0.5 0.25 0.125 0.0625; do
      # shellcheck disable=SC2086
      "$B" render "$V" -o "$W/c.png" --lod $lod --sampling-rate $r --preintegrate $pre $COMMON
      e=$(rmse8 "$W/c.png" "$W/vb_ref.png")
      echo "volbrick lod=$lod rate=$r preintegrate=$pre: rmse8 vs own 16x = $e"
      if python3 -c "import sys; sys.exit(0 if $e <= $vtk_err else 1)"; then
        cands+=("--lod $lod --sampling-rate $r --preintegrate $pre")
      fi
    done
  done
done
# time: every candidate that meets VTK's error, and rate 1 (equal sampling), interleaved with VTK
log="$W/rounds.log"
: >"$log"
for round in 1 2 3; do
  echo "round $round: $(vtkrun 5)" | tee -a "$log"
  echo "round $round: volbrick rate 1 lod 0: frame $(vbframe --lod 0 --sampling-rate 1) ms, process $(vbproc --lod 0 --sampling-rate 1) ms" | tee -a "$log"
  for c in "${cands[@]}"; do
    # shellcheck disable=SC2086
    echo "round $round: volbrick $c: frame $(vbframe $c) ms, process $(vbproc $c) ms" | tee -a "$log"
  done
done
# per round: VTK's median frame against volbrick's rate-1 frame and its fastest equal-error candidate
awk '/vtk 9/ { split($0, m, "median="); vtk[$2] = m[2] + 0 }
  /rate 1 lod 0:/ { split($0, f, "frame "); one[$2] = f[2] + 0 }
  /volbrick --lod/ { split($0, f, "frame "); t = f[2] + 0; c = $0; sub(/^round [0-9]+: volbrick /, "", c); sub(/: frame.*/, "", c)
                     if (!($2 in best) || t < best[$2]) { best[$2] = t; bc[$2] = c } }
  END { for (r in vtk) printf "round %s summary: equal error %s %d ms vs VTK %d ms = %.1fx; equal sampling %d ms = %.1fx\n",
        r, bc[r], best[r], vtk[r], vtk[r] / best[r], one[r], vtk[r] / one[r] }' "$log" | sort
t0=$(date +%s%N); vtkrun 1 >/dev/null; t1=$(date +%s%N)
echo "vtk single-frame process (python, import, 1 frame + 1 turntable frame): $(( (t1 - t0) / 1000000 )) ms"
cut -d' ' -f1-3 /proc/loadavg | sed 's/^/load average: /'
