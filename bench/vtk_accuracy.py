"""Image error of volbrick's and VTK's one-sample-per-voxel frames against 16x supersampled
references (docs/performance.md, "Renderer: image error of both").

usage: python vtk_accuracy.py VB_RATE1.png VB_RATE16.png VTK_SD1.png VTK_SD1_16.png

All four images are read with VTK's PNG reader. volbrick's PNGs are sRGB-encoded and are decoded
to linear with the IEC 61966-2-1 curve; VTK's fixed-point caster writes linear 8-bit values. Each
pair is compared on R, G, B in linear [0, 1] over every pixel (RMSE and largest absolute
difference), so both renderers are measured in the same domain.
"""
import sys

import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy


def read(path):
    r = vtk.vtkPNGReader()
    r.SetFileName(path)
    r.Update()
    img = r.GetOutput()
    w, h, _ = img.GetDimensions()
    a = vtk_to_numpy(img.GetPointData().GetScalars()).reshape(h, w, -1)
    return a[:, :, :3].astype(np.float64) / 255.0


def srgb_to_linear(x):
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def metrics(a, b):
    d = a - b
    return float(np.sqrt(np.mean(d * d))), float(np.max(np.abs(d)))


vb1, vb16, vtk1, vtk16 = sys.argv[1:5]
vb1 = srgb_to_linear(read(vb1))
vb16 = srgb_to_linear(read(vb16))
vtk1 = read(vtk1)
vtk16 = read(vtk16)
for name, a, b in [
    ("volbrick rate 1 vs volbrick 16x reference", vb1, vb16),
    ("vtk sample distance 1 vs vtk 16x reference", vtk1, vtk16),
    ("vtk sample distance 1 vs volbrick 16x reference", vtk1, vb16),
    ("vtk 16x reference vs volbrick 16x reference", vtk16, vb16),
]:
    rmse, mx = metrics(a, b)
    print(f"{name}: rmse={rmse:.3g} max-abs={mx:.3g}")
