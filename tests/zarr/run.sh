#!/usr/bin/env bash
# OME-Zarr export read back by outside readers: zarr-python and ome-zarr-py (from PyPI, in a venv
# this script makes) read every level of a volbrick export, NGFF 0.4 and 0.5, and must get the
# voxels of `volbrick extract --level L`, and each level's spacing and origin as scale and
# translation. usage: tests/zarr/run.sh [VOLBRICK_BINARY]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
vb="$(realpath "${1:-target/debug/volbrick}")"
venv="${ZARR_VENV:-$here/../../target/zarr-venv}"
pins="zarr==3.1.6 ome-zarr==0.18.0 numpy==2.4.6 numcodecs==0.16.6"
if ! "$venv/bin/python" -c "import zarr, ome_zarr, numpy" 2>/dev/null; then
  if ! python3 -m venv "$venv"; then
    echo "tests/zarr/run.sh: python3 -m venv failed (apt-get install -y python3-venv)" >&2
    exit 1
  fi
  if ! "$venv/bin/pip" install -q $pins; then
    echo "tests/zarr/run.sh: FAILED: pip could not install $pins from PyPI (is PyPI reachable?);" \
      "these checks need zarr-python 3 and ome-zarr-py and are not skipped" >&2
    exit 1
  fi
fi
py="$venv/bin/python"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
# A non-cubic volume (41×37×23, x fastest) with a voxel formula that tells the axes apart, and a
# rotated direction (an NRRD with space directions) so that the "direction lost" note shows.
"$py" - <<'PY'
import numpy as np
z, y, x = np.meshgrid(np.arange(23), np.arange(37), np.arange(41), indexing="ij")
v = (x + 100 * y + 3000 * z).astype("<u2")
hdr = ("NRRD0004\ntype: uint16\ndimension: 3\nspace: left-posterior-superior\nsizes: 41 37 23\n"
       "space directions: (0,0.5,0) (-0.7,0,0) (0,0,1.3)\nkinds: domain domain domain\n"
       "endian: little\nencoding: raw\nspace origin: (10,20,30)\n\n")
open("v.nrrd", "wb").write(hdr.encode() + v.tobytes())
PY
"$vb" convert v.nrrd -o v.vbk --brick-size 16 --quiet
"$vb" inspect v.vbk --json > info.json
levels=$("$py" -c "import json; print(len(json.load(open('info.json'))['levels']))")
mkdir raw
for ((l = 0; l < levels; l++)); do
  "$vb" extract v.vbk --level "$l" -o "raw/l$l.raw" 2>/dev/null
done
for ngff in 0.4 0.5; do
  "$vb" extract v.vbk -o "v$ngff.ome.zarr" --ngff "$ngff" 2> msg.txt
  grep -q "direction matrix is not the identity" msg.txt || { echo "no 'direction lost' note for NGFF $ngff" >&2; cat msg.txt >&2; exit 1; }
  # NGFF 0.5 is sharded by default (one shard per level here: each level is below 256 MiB)
  if [ "$ngff" = 0.5 ]; then layout=sharded; else layout=unsharded; fi
  "$py" "$here/check.py" "v$ngff.ome.zarr" info.json raw "$layout"
  # and back: convert the export, level 0 must be the same voxels
  "$vb" convert "v$ngff.ome.zarr" -o "back$ngff.vbk" --quiet
  "$vb" extract "back$ngff.vbk" --level 0 -o "back$ngff.raw" 2>/dev/null
  cmp raw/l0.raw "back$ngff.raw"
done
# Zarr v3 sharding with small shards (--shard-bytes 16K: 2 bricks of 16³ u16 per shard, so
# several shards per level, some clipped at the edges): zarr-python reads the values back
"$vb" extract v.vbk -o vs.ome.zarr --ngff 0.5 --shard-bytes 16K 2> msg.txt
grep -q "shards" msg.txt || { echo "no shard count in: $(cat msg.txt)" >&2; exit 1; }
"$py" "$here/check.py" vs.ome.zarr info.json raw sharded
shards=$(find vs.ome.zarr/0/c -type f | wc -l)
[ "$shards" -gt 1 ] || { echo "--shard-bytes 16K wrote $shards shard(s) at level 0" >&2; exit 1; }
# one shard of more inner chunks than the export encodes at once (64): 100×90×40 in bricks of
# 16³ gives 7×6×3 = 126 at level 0, written out in two batches
"$py" - <<'PY'
import numpy as np
z, y, x = np.meshgrid(np.arange(40), np.arange(90), np.arange(100), indexing="ij")
v = (x + 100 * y + 9000 * z).astype("<u4")
hdr = ("NRRD0004\ntype: uint32\ndimension: 3\nsizes: 100 90 40\n"
       "endian: little\nencoding: raw\n\n")
open("w.nrrd", "wb").write(hdr.encode() + v.tobytes())
PY
"$vb" convert w.nrrd -o w.vbk --brick-size 16 --quiet
"$vb" inspect w.vbk --json > infow.json
levelsw=$("$py" -c "import json; print(len(json.load(open('infow.json'))['levels']))")
mkdir raww
for ((l = 0; l < levelsw; l++)); do
  "$vb" extract w.vbk --level "$l" -o "raww/l$l.raw" 2>/dev/null
done
"$vb" extract w.vbk -o w.ome.zarr --ngff 0.5 2>/dev/null
"$py" "$here/check.py" w.ome.zarr infow.json raww sharded
[ "$(find w.ome.zarr/0/c -type f | wc -l)" = 1 ] || { echo "100×90×40: level 0 is not one shard" >&2; exit 1; }
"$vb" extract v.vbk -o vu.ome.zarr --ngff 0.5 --shard-bytes 0 2>/dev/null
"$py" "$here/check.py" vu.ome.zarr info.json raw unsharded >/dev/null
# no overwrite without --force, and nothing left beside the output
if "$vb" extract v.vbk -o v0.4.ome.zarr 2>/dev/null; then echo "overwrote without --force" >&2; exit 1; fi
"$vb" extract v.vbk -o v0.4.ome.zarr --force 2>/dev/null
"$py" "$here/check.py" v0.4.ome.zarr info.json raw >/dev/null
if ls -a | grep -q '^\.v'; then echo "temporary files left: $(ls -a)" >&2; exit 1; fi
echo "tests/zarr/run.sh: OME-Zarr export read back by zarr-python and ome-zarr-py: ok"
