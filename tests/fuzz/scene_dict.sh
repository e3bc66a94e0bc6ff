#!/usr/bin/env bash
# Prints a libFuzzer dictionary (-dict=) for the scene_file target: the scene's keys (the fields of
# src/render/scene.rs and of a TF control point) as JSON keys and TOML assignments, its enumerated
# values, TOML table headers and a few extreme numbers. bench/fuzz_all.sh writes it at run time.
set -euo pipefail
cd "$(dirname "$0")/../.."
keys=$( (grep -oE '^    pub [a-z_0-9]+:' src/render/scene.rs
  grep -A8 'pub struct ControlPoint' src/render/tf.rs | grep -oE '^    pub [a-z_0-9]+:') |
  sed -E 's/^    pub ([a-z_0-9]+):/\1/' | sort -u)
[ -n "$keys" ] || { echo "scene_dict.sh: no scene fields found in src/render/scene.rs" >&2; exit 1; }
for k in $keys; do printf '"\\"%s\\":"\n"%s = "\n' "$k" "$k"; done
for v in single four display linear nearest dvr tf2d iso clearview mip slice perspective \
  orthographic axial coronal sagittal arbitrary auto ct-bone ct-skin mr default; do
  printf '"\\"%s\\""\n' "$v"
done
for k in camera tf shading clearview slice; do printf '"[%s]"\n' "$k"; done
printf '"[[lights]]"\n"[[clip_planes]]"\n"[[tf.points]]"\n'
printf '"%s"\n' true false null 1e308 -0.0 NaN inf 4294967296 '[0,0,0]' '[1,0,0]'
