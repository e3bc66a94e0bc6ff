"""Frame time of VTK's vtkFixedPointVolumeRayCastMapper (CPU ray caster) on the same 256³ u8 raw
volume and 1D transfer function as `volbrick render` (docs/performance.md, "Renderer").

usage: python vtk_fixedpoint.py VOLUME.raw N SIZE THREADS SHADE(0|1) [FRAMES] [OUT.png] [SAMPLE_DISTANCE]
(OUT.png is written after the turntable, which ends where it started; SAMPLE_DISTANCE in voxels,
default 1: one sample per voxel; 0.0625 renders a 16x supersampled reference)
Run offscreen: DISPLAY unset, VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow (or OSMesa).
"""
import sys, time
import vtk

path, n, size, threads, shade = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
frames = int(sys.argv[6]) if len(sys.argv) > 6 else 5
sample_distance = float(sys.argv[8]) if len(sys.argv) > 8 else 1.0
data = open(path, "rb").read()
imp = vtk.vtkImageImport()
imp.CopyImportVoidPointer(data, len(data))
imp.SetDataScalarTypeToUnsignedChar()
imp.SetNumberOfScalarComponents(1)
imp.SetWholeExtent(0, n - 1, 0, n - 1, 0, n - 1)
imp.SetDataExtentToWholeExtent()
imp.Update()

# same control points as the volbrick run (value, rgb, opacity per voxel)
pts = [(25.5, (0.5, 0.1, 0.05), 0.0), (102.0, (0.9, 0.5, 0.2), 0.08),
       (178.5, (1.0, 0.85, 0.6), 0.3), (255.0, (1.0, 1.0, 1.0), 0.6)]
ctf = vtk.vtkColorTransferFunction()
otf = vtk.vtkPiecewiseFunction()
otf.AddPoint(0.0, 0.0)
for v, c, a in pts:
    ctf.AddRGBPoint(v, *c)
    otf.AddPoint(v, a)
prop = vtk.vtkVolumeProperty()
prop.SetColor(ctf)
prop.SetScalarOpacity(otf)
prop.SetScalarOpacityUnitDistance(1.0)
prop.SetInterpolationTypeToLinear()
if shade:
    prop.ShadeOn()
    prop.SetAmbient(0.25); prop.SetDiffuse(0.75); prop.SetSpecular(0.3); prop.SetSpecularPower(32)

mapper = vtk.vtkFixedPointVolumeRayCastMapper()
mapper.SetInputConnection(imp.GetOutputPort())
mapper.SetSampleDistance(sample_distance)          # 1: one sample per voxel
mapper.SetInteractiveSampleDistance(sample_distance)
mapper.SetImageSampleDistance(1.0)     # one ray per pixel
mapper.SetAutoAdjustSampleDistances(0)
mapper.SetNumberOfThreads(threads)
vol = vtk.vtkVolume()
vol.SetMapper(mapper)
vol.SetProperty(prop)

ren = vtk.vtkRenderer()
ren.AddVolume(vol)
ren.SetBackground(0, 0, 0)
win = vtk.vtkRenderWindow()
win.SetOffScreenRendering(1)
win.SetSize(size, size)
win.AddRenderer(ren)
cam = ren.GetActiveCamera()
c = (n - 1) / 2
cam.SetFocalPoint(c, c, c)
cam.SetPosition(c, c - 3.0 * n, c)
cam.SetViewUp(0, 0, 1)
cam.SetViewAngle(30)
ren.ResetCameraClippingRange()

t0 = time.perf_counter(); win.Render(); first = time.perf_counter() - t0
times = []
for i in range(frames):
    cam.Azimuth(360.0 / frames)
    ren.ResetCameraClippingRange()
    t0 = time.perf_counter(); win.Render(); times.append(time.perf_counter() - t0)
times.sort()
if len(sys.argv) > 7:
    w2i = vtk.vtkWindowToImageFilter(); w2i.SetInput(win); w2i.Update()
    wr = vtk.vtkPNGWriter(); wr.SetFileName(sys.argv[7]); wr.SetInputConnection(w2i.GetOutputPort()); wr.Write()
print(f"vtk {vtk.vtkVersion.GetVTKVersion()} {win.GetClassName()} threads={threads} shade={shade} "
      f"sample_distance={sample_distance} "
      f"first={first*1000:.0f}ms median={times[len(times)//2]*1000:.0f}ms min={times[0]*1000:.0f}ms")
