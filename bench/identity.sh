#!/usr/bin/env bash
# Behaviour check for refactoring: runs the same fixed set of converts, extracts, inspects and
# renders with two volbrick binaries and compares every output with `cmp`.
#
#   bench/identity.sh OLD_BINARY NEW_BINARY [WORK_DIR]
#
# Covers every reader, voxel type, codec, filter and brick size the container writes, and every
# render mode and layout (PNG and EXR, scalar and 8-wide paths, a coarser level, render from a
# scan). Prints one line per output and a summary; exits 1 if any output differs or if one
# binary fails where the other does not.
set -euo pipefail

old=${1:?usage: bench/identity.sh OLD_BINARY NEW_BINARY [WORK_DIR]}
new=${2:?usage: bench/identity.sh OLD_BINARY NEW_BINARY [WORK_DIR]}
root=$(cd "$(dirname "$0")/.." && pwd)
work=${3:-$(mktemp -d "${TMPDIR:-/tmp}/volbrick-identity.XXXXXX")}
mkdir -p "$work/in" "$work/old" "$work/new"
fx="$root/fixtures"

# Synthetic raw volumes of every voxel type: a prime-sized smooth field with a few extremes.
python3 - "$work/in" <<'EOF'
import math, struct, sys
out = sys.argv[1]
nx, ny, nz = 61, 47, 37
kinds = {"u8": ("B", 0, 255), "i8": ("b", -128, 127), "u16": ("H", 0, 65535),
         "i16": ("h", -32768, 32767), "u32": ("I", 0, 4294967295),
         "i32": ("i", -2147483648, 2147483647), "f32": ("f", None, None), "f64": ("d", None, None)}
for name, (code, lo, hi) in kinds.items():
    vals = []
    for z in range(nz):
        for y in range(ny):
            for x in range(nx):
                r = math.sqrt((x - 30.5) ** 2 + (y - 20.0) ** 2 + ((z - 18.0) * 1.3) ** 2)
                f = 0.5 + 0.5 * math.cos(r / 4.0) * math.exp(-r / 40.0)
                if lo is None:
                    v = f * 1000.0 - 200.0
                    if name == "f32" and (x, y, z) == (3, 4, 5):
                        v = float("nan")
                    if name == "f32" and (x, y, z) == (40, 30, 20):
                        v = float("inf")
                else:
                    v = int(round(lo + f * (hi - lo)))
                    if (x, y, z) == (0, 0, 0):
                        v = hi
                vals.append(v)
    with open(f"{out}/{name}.raw", "wb") as fh:
        fh.write(struct.pack(f"<{len(vals)}{code}", *vals))
EOF

fail=0
same=0
run_both() { # NAME OUTFILE_SUFFIX ARGS... ; %OUT% in ARGS becomes the output path
  local name=$1 suffix=$2
  shift 2
  local rc_old=0 rc_new=0 args_old=() args_new=() a
  for a in "$@"; do
    args_old+=("${a//%OUT%/$work/old/$name$suffix}")
    args_new+=("${a//%OUT%/$work/new/$name$suffix}")
  done
  "$old" "${args_old[@]}" >"$work/old/$name.stdout" 2>"$work/old/$name.stderr" || rc_old=$?
  "$new" "${args_new[@]}" >"$work/new/$name.stdout" 2>"$work/new/$name.stderr" || rc_new=$?
  if [ "$rc_old" != "$rc_new" ]; then
    echo "DIFFERS  $name: exit $rc_old (old) vs $rc_new (new)"; fail=$((fail + 1)); return
  fi
  if [ -n "$suffix" ] && [ "$rc_old" = 0 ]; then
    if cmp -s "$work/old/$name$suffix" "$work/new/$name$suffix"; then
      echo "same     $name$suffix"; same=$((same + 1))
    else
      echo "DIFFERS  $name$suffix"; fail=$((fail + 1))
    fi
  else
    echo "same     $name (exit $rc_old)"; same=$((same + 1))
  fi
}
vbk() { echo "$work/old/$1.vbk"; } # containers are compared, then the old one feeds both

d=61,47,37
# Containers: every voxel type; codecs, filters and brick sizes on a few of them.
for t in u8 i8 u16 i16 u32 i32 f32 f64; do
  run_both "raw-$t" .vbk convert "$work/in/$t.raw" --dims $d --type $t --spacing 0.8,0.9,1.7 \
    --origin -3,2,5 --brick-size 16 -o %OUT% --quiet
done
for f in mean nearest min max mode; do
  run_both "filter-$f" .vbk convert "$work/in/i16.raw" --dims $d --type i16 --filter $f \
    --brick-size 16 -o %OUT% --quiet
done
for c in none zstd:1 zstd:9; do
  run_both "codec-${c/:/}" .vbk convert "$work/in/u16.raw" --dims $d --type u16 --codec $c \
    --brick-size 32 -o %OUT% --quiet
done
run_both brick64 .vbk convert "$work/in/f32.raw" --dims $d --type f32 --brick-size 64 -o %OUT% --quiet
# Real files from each reader.
run_both sample .vbk convert "$fx/sample/ct_phantom.nrrd" --brick-size 32 -o %OUT% --quiet
run_both nrrd-bz2 .vbk convert "$fx/nrrd/pynrrd_big_i32_bz2.nrrd" -o %OUT% --quiet
run_both nrrd-gz .vbk convert "$fx/nrrd/pynrrd_big_f64_gz.nrrd" -o %OUT% --quiet
run_both mha-zlib .vbk convert "$fx/metaimage/sitk_i16_z.mha" -o %OUT% --quiet
run_both mha-vec3 .vbk convert "$fx/metaimage/sitk_vec3_f32.mha" -o %OUT% --quiet
run_both nifti .vbk convert "$fx/nifti/nib_i16_sform.nii.gz" -o %OUT% --quiet
run_both dicom .vbk convert "$fx/dicom/series/oblique" -o %OUT% --quiet
tif=$(ls "$fx"/tiff/*.tif | head -1)
run_both tiff .vbk convert "$tif" -o %OUT% --quiet

# Reading containers back.
for c in raw-u8 raw-f32 sample dicom; do
  run_both "inspect-$c" "" inspect "$(vbk $c)" --json --bricks
  cp "$work/old/inspect-$c.stdout" "$work/old/inspect-$c.json"
  cp "$work/new/inspect-$c.stdout" "$work/new/inspect-$c.json"
  cmp -s "$work/old/inspect-$c.json" "$work/new/inspect-$c.json" \
    || { echo "DIFFERS  inspect-$c.json"; fail=$((fail + 1)); }
  run_both "verify-$c" "" verify "$(vbk $c)"
done
run_both extract-l1 .nrrd extract "$(vbk sample)" --level 1 -o %OUT%
run_both extract-region .raw extract "$(vbk raw-i16)" --level 0 --region 3,4,5:40,30,20 -o %OUT%

# Renders: every mode on every renderable type, PNG and EXR, scalar and 8-wide, layouts, LoD.
r=(--size 96x80 --threads 2)
for c in raw-u8 raw-u16 raw-i16 raw-f32 sample; do
  for m in dvr tf2d iso clearview mip slice; do
    run_both "render-$c-$m" .png render "$(vbk $c)" --mode $m "${r[@]}" -o %OUT%
  done
  run_both "render-$c-dvr-exr" .exr render "$(vbk $c)" --mode dvr "${r[@]}" -o %OUT%
  run_both "render-$c-iso-depth" .exr render "$(vbk $c)" --mode iso --depth "${r[@]}" -o %OUT%
  run_both "render-$c-dvr-scalar" .png render "$(vbk $c)" --mode dvr --no-simd "${r[@]}" -o %OUT%
done
run_both render-four .png render "$(vbk sample)" --layout four --size 160x160 -o %OUT%
run_both render-lod1 .png render "$(vbk sample)" --lod 1 "${r[@]}" -o %OUT%
run_both render-shaded .png render "$(vbk sample)" --mode dvr --shading on --sampling-rate 2 "${r[@]}" -o %OUT%
run_both render-persp .png render "$(vbk sample)" --projection perspective --azimuth 40 --elevation 25 "${r[@]}" -o %OUT%
run_both render-clip .png render "$(vbk raw-f32)" --clip 20,20,15,1,0.3,0 --mode dvr "${r[@]}" -o %OUT%
run_both render-noskip .png render "$(vbk sample)" --no-skip --no-jitter "${r[@]}" -o %OUT%
run_both render-scan .png render "$fx/sample/ct_phantom.nrrd" "${r[@]}" -o %OUT%
run_both render-frames "" render "$(vbk sample)" --frames 3 "${r[@]}" -o "%OUT%.png"
for i in 0 1 2; do # frame files are NAME_000I.png
  f=render-frames_000$i.png
  if cmp -s "$work/old/$f" "$work/new/$f"; then
    echo "same     $f"; same=$((same + 1))
  else
    echo "DIFFERS  $f"; fail=$((fail + 1))
  fi
done
# A 16-brick container of the sample, rendered (brick seams, skipping grid).
run_both sample16 .vbk convert "$fx/sample/ct_phantom.nrrd" --brick-size 16 -o %OUT% --quiet
run_both render-sample16 .png render "$(vbk sample16)" --mode dvr "${r[@]}" -o %OUT%

# Rendering features: pre-integrated TF, adaptive step, window greys, colour and two-component
# volumes (the colour folds), progressive subframes.
run_both render-preint .png render "$(vbk sample)" --mode dvr --preintegrate on --sampling-rate 0.5 \
  "${r[@]}" -o %OUT%
run_both render-preint-shaded .png render "$(vbk raw-f32)" --mode dvr --preintegrate on --shading on \
  "${r[@]}" -o %OUT%
run_both render-adaptive .png render "$(vbk sample)" --mode dvr --adaptive-step 0.02 "${r[@]}" -o %OUT%
run_both render-adaptive-scalar .png render "$(vbk sample)" --mode dvr --adaptive-step 0.02 --no-simd \
  "${r[@]}" -o %OUT%
for m in mip slice; do
  run_both "render-greys-linear-$m" .exr render "$(vbk sample)" --mode $m --window-greys linear \
    "${r[@]}" -o %OUT%
done
for c in constant_rgba_u8.nrrd constant_rgb_u16.mha gradient_rgb_u8.tif quadrants_pair_u8.nrrd; do
  run_both "colour-${c%%.*}" .vbk convert "$fx/colour/$c" --brick-size 16 -o %OUT% --quiet
  for m in dvr tf2d mip slice; do
    run_both "render-colour-${c%%.*}-$m" .exr render "$(vbk "colour-${c%%.*}")" --mode $m "${r[@]}" -o %OUT%
  done
  run_both "render-colour-${c%%.*}-linear" .png render "$(vbk "colour-${c%%.*}")" --mode dvr \
    --volume-colors linear "${r[@]}" -o %OUT%
done
run_both render-progressive .png render "$(vbk sample)" --progressive %OUT%.d --subframes 3 \
  "${r[@]}" -o %OUT%
list() { (cd "$work/$1" && find render-progressive.png.d -type f | sort); }
[ "$(list old)" = "$(list new)" ] || { echo "DIFFERS  render-progressive.png.d (files)"; fail=$((fail + 1)); }
for f in $(list old); do
  if cmp -s "$work/old/$f" "$work/new/$f"; then
    echo "same     $f"; same=$((same + 1))
  else
    echo "DIFFERS  $f"; fail=$((fail + 1))
  fi
done

echo "identity: $same outputs identical, $fail differ (old $old, new $new, work $work)"
[ "$fail" = 0 ]
