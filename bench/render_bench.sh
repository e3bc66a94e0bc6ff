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
# each setting with the 8-wide path (default) and with the scalar path (--no-simd, the same image)
for sh in off on; do
  for t in 1 2; do
    for path in simd scalar; do
      flag=""
      [ "$path" = scalar ] && flag="--no-simd"
      for i in 1 2 3; do
        # shellcheck disable=SC2086
        "$B" render "$W/u8.vbk" -o "$W/vb_$sh$t$path.png" --size 512x512 --lod 0 --sampling-rate 1 \
          --shading $sh --threads $t --distance 768 --fov 30 $TF --force --stats $flag 2>&1 \
          | grep -o "load_ms=.*" | sed "s/^/volbrick $path shading=$sh threads=$t run=$i /"
      done
      # turntable: 5 frames, later frames served from the brick cache
      # shellcheck disable=SC2086
      "$B" render "$W/u8.vbk" -o "$W/turn_$sh$t$path.png" --frames 5 --size 512x512 --lod 0 \
        --shading $sh --threads $t --distance 768 --fov 30 $TF --force --stats --quiet $flag 2>&1 \
        | grep -o "frame=[0-9]*\|load_ms=.*" | paste -sd' ' \
        | sed "s/^/volbrick $path turntable shading=$sh threads=$t /"
    done
    cmp "$W/vb_$sh${t}simd.png" "$W/vb_$sh${t}scalar.png" && echo "shading=$sh threads=$t: 8-wide and scalar PNGs identical"
  done
done
# accuracy: the one-sample-per-voxel image against a 16× supersampled reference (linear EXR,
# same camera, jitter and TF; shading off and on)
for sh in off on; do
  # shellcheck disable=SC2086
  "$B" render "$W/u8.vbk" -o "$W/ref_$sh.exr" --size 512x512 --lod 0 --sampling-rate 16 \
    --shading $sh --threads 2 --distance 768 --fov 30 $TF --force --quiet
  # shellcheck disable=SC2086
  "$B" render "$W/u8.vbk" -o "$W/r1_$sh.exr" --size 512x512 --lod 0 --sampling-rate 1 \
    --shading $sh --threads 2 --distance 768 --fov 30 $TF --force --quiet
  "$B" compare "$W/ref_$sh.exr" "$W/r1_$sh.exr" --json --max-rmse 1 \
    | python3 -c "import json,sys; m=json.load(sys.stdin)['metrics']; print('volbrick rate 1 vs 16x reference shading=$sh rmse=%s max-abs=%s' % (m['rmse']['value'], m['max-abs']['value']))"
done
if [ -n "$PY" ]; then
  for sh in 0 1; do
    for t in 1 2; do
      env -u DISPLAY VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow "$PY" bench/vtk_fixedpoint.py \
        "$W/u8_256.raw" 256 512 $t $sh 5 "$W/vtk_$sh$t.png"
    done
  done
  # image error of both renderers (unshaded), each against its own 16x supersampled reference
  # and across, in linear [0, 1] on R, G, B (bench/vtk_accuracy.py)
  env -u DISPLAY VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow "$PY" bench/vtk_fixedpoint.py \
    "$W/u8_256.raw" 256 512 2 0 1 "$W/vtk_sd16.png" 0.0625
  for r in 1 16; do
    # shellcheck disable=SC2086
    "$B" render "$W/u8.vbk" -o "$W/vb_rate$r.png" --size 512x512 --lod 0 --sampling-rate $r \
      --shading off --threads 2 --distance 768 --fov 30 $TF --force --quiet
  done
  "$PY" bench/vtk_accuracy.py "$W/vb_rate1.png" "$W/vb_rate16.png" "$W/vtk_01.png" "$W/vtk_sd16.png"
  # volbrick at fewer samples per voxel: frame time (turntable frames 2-4) and image error
  for r in 0.125 0.25 0.5; do
    # shellcheck disable=SC2086
    "$B" render "$W/u8.vbk" -o "$W/vb_low$r.png" --frames 4 --size 512x512 --lod 0 \
      --sampling-rate $r --shading off --threads 1 --distance 768 --fov 30 $TF --force --stats \
      --quiet 2>&1 | grep -o " ms=[0-9]*" | paste -sd' ' | sed "s/^/volbrick rate $r threads=1 frames:/"
    "$PY" bench/vtk_accuracy.py "$W/vb_low${r}_0000.png" "$W/vb_rate16.png" "$W/vtk_01.png" \
      "$W/vtk_sd16.png" | sed -n "1s/rate 1/rate $r/p"
  done
fi
