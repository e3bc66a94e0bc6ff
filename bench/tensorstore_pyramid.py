"""Peer baseline for docs/performance.md: TensorStore writes level 0 and a 2× mean pyramid of a
raw u16 volume to zarr3 with zstd level 3 (64³ chunks, like volbrick's default bricks).

usage: python tensorstore_pyramid.py IN.raw NX NY NZ OUT_DIR
"""
import sys
import time

import numpy as np
import tensorstore as ts

path, nx, ny, nz, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
t0 = time.perf_counter()
vol = np.fromfile(path, dtype="<u2").reshape(nz, ny, nx)


def create(level, shape):
    return ts.open(
        {
            "driver": "zarr3",
            "kvstore": {"driver": "file", "path": f"{out}/{level}"},
            "metadata": {
                "shape": list(shape),
                "data_type": "uint16",
                "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": [64, 64, 64]}},
                "codecs": [
                    {"name": "bytes", "configuration": {"endian": "little"}},
                    {"name": "zstd", "configuration": {"level": 3}},
                ],
            },
            "create": True,
            "delete_existing": True,
        }
    ).result()


level = 0
dst = create(0, vol.shape)
dst.write(vol).result()
src = dst
while max(src.shape) > 64:
    level += 1
    view = ts.downsample(src, [2, 2, 2], method="mean")
    dst = create(level, view.shape)
    dst.write(view).result()
    src = dst
print(f"tensorstore: {level + 1} levels in {time.perf_counter() - t0:.3f} s")
