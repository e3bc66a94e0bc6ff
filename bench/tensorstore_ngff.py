"""Peer baseline for `volbrick extract -o OUT.ome.zarr` (docs/performance.md, "OME-Zarr export"):
TensorStore writes the same chunks, every level of an existing OME-Zarr store with the same
array metadata (shape, chunk shape, zstd level 3, key layout), from arrays already in memory.
Prints the seconds of the write alone (reading the levels in is not timed).

usage: python tensorstore_ngff.py SRC.ome.zarr OUT_DIR 0.4|0.5
"""
import json
import os
import shutil
import sys
import time

import tensorstore as ts

src, out, ngff = sys.argv[1], sys.argv[2], sys.argv[3]
driver = "zarr" if ngff == "0.4" else "zarr3"
levels = []
for name in sorted(os.listdir(src), key=lambda n: (len(n), n)):
    if not name.isdigit():
        continue
    arr = ts.open({"driver": driver, "kvstore": {"driver": "file", "path": f"{src}/{name}"}}).result()
    meta_file = ".zarray" if driver == "zarr" else "zarr.json"
    with open(f"{src}/{name}/{meta_file}") as fh:
        meta = json.load(fh)
    for k in ("node_type", "attributes"):
        meta.pop(k, None)
    levels.append((name, arr.read().result(), meta))
if os.path.exists(out):
    shutil.rmtree(out)
t0 = time.perf_counter()
for name, data, meta in levels:
    spec = {"driver": driver, "kvstore": {"driver": "file", "path": f"{out}/{name}"},
            "metadata": meta, "create": True}
    dst = ts.open(spec).result()
    dst.write(data).result()
t = time.perf_counter() - t0
print(json.dumps({"levels": len(levels), "seconds": round(t, 3)}))
