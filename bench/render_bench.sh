#!/usr/bin/env bash
# Renderer frame time: 256³ u8 volume, 512×512, 1D TF, one sample per voxel, level 0.
# usage: bench/render_bench.sh [WORKDIR] [VTK_PYTHON]   (run from the repository root after
#        cargo build --release; VTK_PYTHON: a python with `vtk` installed, optional)
set -euo pipefail
W=${1:-/tmp/volbrick-render-bench}
PY=${2:-}
B=$(pwd)/target/release/volbrick
mkdir -p "$W"
[ -f "$W/u8_256.raw" ] || python3 bench/phantom.py 256 "$W/u8_256.raw" u8
[ -f "$W/u8.vbk" ] || "$B" convert "$W/u8_256.raw" -o "$W/u8.vbk" --dims 256,256,256 --type u8 --brick-size 32 --quiet --no-fsync
TF="--tf-point 25.5:0.5,0.1,0.05:0 --tf-point 102:0.9,0.5,0.2:0.08 --tf-point 178.5:1,0.85,0.6:0.3 --tf-point 255:1,1,1:0.6"
for sh in off on; do
  for t in 1 2; do
    for i in 1 2 3; do
      # shellcheck disable=SC2086
      "$B" render "$W/u8.vbk" -o "$W/vb_$sh$t.png" --size 512x512 --lod 0 --sampling-rate 1 \
        --shading $sh --threads $t --distance 768 --fov 30 $TF --force --stats 2>&1 \
        | grep -o "load_ms=.*" | sed "s/^/volbrick shading=$sh threads=$t run=$i /"
    done
    # turntable: 5 frames, later frames served from the brick cache
    # shellcheck disable=SC2086
    "$B" render "$W/u8.vbk" -o "$W/turn_$sh$t.png" --frames 5 --size 512x512 --lod 0 \
      --shading $sh --threads $t --distance 768 --fov 30 $TF --force --stats --quiet 2>&1 \
      | grep -o "frame=[0-9]*\|load_ms=.*" | paste -sd' ' | sed "s/^/volbrick turntable shading=$sh threads=$t /"
  done
done
if [ -n "$PY" ]; then
  for sh in 0 1; do
    for t in 1 2; do
      env -u DISPLAY VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow "$PY" bench/vtk_fixedpoint.py \
        "$W/u8_256.raw" 256 512 $t $sh 5 "$W/vtk_$sh$t.png"
    done
  done
fi
