#!/usr/bin/env python
"""VTK's side of a benchmark scene on any volume. Prints ONE JSON line.

  python peer_vtk_scene.py --mapper fixed|gpu --mode composite|mip|iso [--shade]
        (--volume FILE.nrrd | --field ml --size N) --tf SCENE.json --window LO:HI [--iso V]
        [--image 512] [--frames 20] [--sample 0.5] [--threads 2]
        [--backend osmesa|egl] [--png out.png] [--peers DIR]

The scene is SCENE.md's (shared/bench/peers) with the volume and transfer
function swapped: focal point at the volume's centre, first position along
(1.6, 0.9, 1.2) from it, view up +z, 30 degree perspective, then VTK's
ResetCamera (the bounding sphere just fits); sample distance --sample voxels,
trilinear, opacity per unit length of one voxel (the smallest spacing), Phong
0.2/0.7/0.3/20 with a headlight when shaded; frame 0 reported apart, then
--frames frames each after turning the camera 360/frames degrees about the view
up, each timed with Render() + WaitForCompletion().

The transfer function is a ParaView colour-map JSON file (RGBPoints x,r,g,b;
Points x,alpha,midpoint,sharpness) in data units, the very file voxray reads
with `--tf`. voxray maps a file's span of points onto `--window`, so the
points must span the window exactly (checked here).

Volumes are read here from the NRRD file itself (raw or gzip, any scalar
type), so both renderers get the same voxels; or `--field ml --size N` is
SCENE.md's field from the peers' volgen.py (what peer_vtk.py renders, and
voxray's `bench --volume-size N`). Run it with the peers' venv
(shared/bench/peers/setup.sh), which has VTK 9.7.2 and numpy; cpuload.py and
volgen.py are taken from --peers (default ~/.cache/voxray-peers).

Unlike peer_vtk.py, the scene's headlight is made here, with a white ambient
colour: vtkFixedPointVolumeRayCastMapper multiplies the material's ambient by
the light's ambient colour, black in VTK's default light, so with the default
light it draws no ambient term at all (its shaded images come out about 0.7
times as bright as the GPU mapper's and voxray's). The GPU mapper's image is
the same with either light.
"""
import argparse, gzip, json, os, statistics, sys, time

ap = argparse.ArgumentParser()
ap.add_argument("--mapper", default="fixed", choices=["fixed", "gpu"])
ap.add_argument("--mode", default="composite", choices=["composite", "mip", "iso"])
ap.add_argument("--shade", action="store_true")
ap.add_argument("--volume", help="NRRD file (.nrrd, raw or gzip encoding)")
ap.add_argument("--field", choices=["ml", "blobs"], help="instead of --volume: a volgen.py field")
ap.add_argument("--size", type=int, default=256, help="--field: the volume's edge")
ap.add_argument("--tf", required=True, help="ParaView colour-map JSON (first preset with RGBPoints)")
ap.add_argument("--window", required=True, help="LO:HI in data units; the TF's points must span it")
ap.add_argument("--iso", type=float, default=None, help="isovalue (iso mode)")
ap.add_argument("--image", type=int, default=512)
ap.add_argument("--frames", type=int, default=20)
ap.add_argument("--threads", type=int, default=2,
                help="vtkMultiThreader global max (0 = leave VTK default)")
ap.add_argument("--sample", type=float, default=0.5, help="sample distance in voxels (smallest spacing)")
ap.add_argument("--backend", default="osmesa", choices=["osmesa", "egl", "x"])
ap.add_argument("--png", default=None)
ap.add_argument("--peers", default=os.path.expanduser("~/.cache/voxray-peers"))
a = ap.parse_args()

if (a.volume is None) == (a.field is None):
    sys.exit("give --volume FILE or --field NAME")
if a.frames < 1:
    sys.exit("--frames must be at least 1")
if a.mode == "iso" and a.iso is None:
    sys.exit("--mode iso needs --iso")
if a.shade and a.mode != "composite":
    sys.exit("--shade shades composite renders only")

# Must be set before vtk's rendering module is imported.
if a.backend == "osmesa":
    os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkOSOpenGLRenderWindow"
elif a.backend == "egl":
    os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"

LOAD0 = [round(x, 2) for x in os.getloadavg()]
sys.path.insert(0, a.peers)
import numpy as np  # noqa: E402
import cpuload  # noqa: E402
import vtk  # noqa: E402
from vtk.util.numpy_support import numpy_to_vtk  # noqa: E402

NRRD_TYPES = {
    "uchar": "u1", "unsigned char": "u1", "uint8": "u1", "uint8_t": "u1",
    "signed char": "i1", "int8": "i1", "int8_t": "i1",
    "short": "i2", "int16": "i2", "int16_t": "i2", "signed short": "i2", "short int": "i2",
    "ushort": "u2", "unsigned short": "u2", "uint16": "u2", "uint16_t": "u2",
    "int": "i4", "int32": "i4", "int32_t": "i4", "signed int": "i4",
    "uint": "u4", "unsigned int": "u4", "uint32": "u4", "uint32_t": "u4",
    "float": "f4", "double": "f8",
}
VTK_TYPES = {"u1": vtk.VTK_UNSIGNED_CHAR, "i1": vtk.VTK_SIGNED_CHAR, "i2": vtk.VTK_SHORT,
             "u2": vtk.VTK_UNSIGNED_SHORT, "i4": vtk.VTK_INT, "u4": vtk.VTK_UNSIGNED_INT,
             "f4": vtk.VTK_FLOAT, "f8": vtk.VTK_DOUBLE}


def read_nrrd(path):
    """(array shaped (nz, ny, nx), x fastest; spacing (sx, sy, sz)) of a 3-D NRRD
    with its data attached (raw or gzip). Raw data is read straight into one
    array (np.fromfile): a 2048³ volume costs its 8 GiB once, not three times."""
    with open(path, "rb") as f:
        head = b""
        while not head.endswith(b"\n\n"):
            line = f.readline()
            if not line:
                raise SystemExit(f"{path}: not an attached-data NRRD file")
            head += line
            if len(head) > 1 << 20:
                raise SystemExit(f"{path}: no end to the NRRD header in its first MiB")
        offset = len(head)
    if not head.startswith(b"NRRD"):
        raise SystemExit(f"{path}: not an attached-data NRRD file")
    fields = {}
    for line in head.decode("latin-1").splitlines()[1:]:
        if line.startswith("#") or ":" not in line:
            continue
        k, v = line.split(":", 1)
        fields[k.strip().lower()] = v.strip().lstrip("=").strip()
    sizes = [int(s) for s in fields["sizes"].split()]
    if len(sizes) != 3:
        raise SystemExit(f"{path}: {len(sizes)}-D, expected 3-D")
    code = NRRD_TYPES.get(fields["type"].lower())
    if code is None:
        raise SystemExit(f"{path}: scalar type {fields['type']} not handled")
    enc = fields.get("encoding", "raw").lower()
    order = "<" if fields.get("endian", "little") == "little" else ">"
    n = sizes[0] * sizes[1] * sizes[2]
    if enc in ("gzip", "gz"):
        with open(path, "rb") as f:
            f.seek(offset)
            data = gzip.decompress(f.read())
        arr = np.frombuffer(data, np.dtype(order + code), count=n)
    elif enc == "raw":
        arr = np.fromfile(path, np.dtype(order + code), count=n, offset=offset)
    else:
        raise SystemExit(f"{path}: encoding {enc} not handled")
    arr = arr.astype(code, copy=False)
    spacing = [1.0, 1.0, 1.0]
    if "spacings" in fields:
        spacing = [float(s) for s in fields["spacings"].split()]
    elif "space directions" in fields:
        vecs = [v.strip("() ").split(",") for v in fields["space directions"].split(") (")]
        spacing = [float(np.linalg.norm([float(c) for c in v])) for v in vecs]
    return arr.reshape(sizes[2], sizes[1], sizes[0]), spacing


def read_tf(path):
    with open(path) as f:
        v = json.load(f)
    presets = v if isinstance(v, list) else [v]
    p = next(p for p in presets if "RGBPoints" in p)
    rgb = [tuple(p["RGBPoints"][i:i + 4]) for i in range(0, len(p["RGBPoints"]), 4)]
    pts = p.get("Points")
    op = [tuple(pts[i:i + 4]) for i in range(0, len(pts), 4)] if pts else None
    return p.get("Name", "unnamed"), rgb, op


t0 = time.perf_counter()
if a.volume:
    vol, spacing = read_nrrd(a.volume)
else:
    import volgen  # noqa: E402
    vol, spacing = volgen.make_volume(a.size, a.field), [1.0, 1.0, 1.0]
t_read = time.perf_counter() - t0
nz, ny, nx = vol.shape
unit = min(spacing)

lo, hi = (float(x) for x in a.window.split(":"))
tf_name, rgb_points, opacity_points = read_tf(a.tf)
xs = [p[0] for p in rgb_points] + [p[0] for p in (opacity_points or [])]
if abs(min(xs) - lo) > 1e-6 or abs(max(xs) - hi) > 1e-6:
    sys.exit(f"{a.tf}: its points span {min(xs)}..{max(xs)}, not the window {lo}..{hi} "
             "(voxray maps the file's span onto the window: they must agree)")

img = vtk.vtkImageData()
img.SetDimensions(nx, ny, nz)
img.SetSpacing(*spacing)
img.SetOrigin(0.0, 0.0, 0.0)
# deep=0: VTK reads the array in place (kept alive by `vol`), so the voxels are held once.
vol = np.ascontiguousarray(vol)
arr = numpy_to_vtk(vol.ravel(), deep=0, array_type=VTK_TYPES[vol.dtype.str[1:]])
arr.SetName("density")
img.GetPointData().SetScalars(arr)

ctf = vtk.vtkColorTransferFunction()
for x, r, g, b in rgb_points:
    ctf.AddRGBPoint(x, r, g, b)
otf = vtk.vtkPiecewiseFunction()
for x, alpha, mid, sharp in (opacity_points or [(lo, 0.0, 0.5, 0.0), (hi, 1.0, 0.5, 0.0)]):
    otf.AddPoint(x, alpha, mid, sharp)

prop = vtk.vtkVolumeProperty()
prop.SetColor(ctf)
prop.SetScalarOpacity(otf)
prop.SetScalarOpacityUnitDistance(unit)
prop.SetInterpolationTypeToLinear()
if a.shade or a.mode == "iso":
    prop.ShadeOn()
    prop.SetAmbient(0.2); prop.SetDiffuse(0.7); prop.SetSpecular(0.3); prop.SetSpecularPower(20)
else:
    prop.ShadeOff()

if a.mapper == "fixed":
    if a.mode == "iso":
        print(json.dumps({"renderer": "vtk-fixed", "mode": "iso",
                          "error": "isosurface blend not supported by vtkFixedPointVolumeRayCastMapper"}))
        sys.exit(0)
    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetImageSampleDistance(1.0)
    mapper.SetInteractiveSampleDistance(a.sample * unit)
else:
    mapper = vtk.vtkGPUVolumeRayCastMapper()
    mapper.UseJitteringOff()
    mapper.SetImageSampleDistance(1.0)
mapper.SetInputData(img)
mapper.AutoAdjustSampleDistancesOff()
mapper.LockSampleDistanceToInputSpacingOff()
mapper.SetSampleDistance(a.sample * unit)
if a.mode == "composite":
    mapper.SetBlendModeToComposite()
elif a.mode == "mip":
    mapper.SetBlendModeToMaximumIntensity()
else:
    mapper.SetBlendModeToIsoSurface()
    prop.GetIsoSurfaceValues().SetValue(0, a.iso)
    # iso mode: opaque surface colour from the CTF, opacity from the OTF at the isovalue
    otf.RemoveAllPoints(); otf.AddPoint(lo, 1.0); otf.AddPoint(hi, 1.0)

actor = vtk.vtkVolume()
actor.SetMapper(mapper)
actor.SetProperty(prop)

ren = vtk.vtkRenderer()
ren.SetBackground(0.0, 0.0, 0.0)
ren.AddVolume(actor)
# The headlight VTK would make, but with a white ambient colour (see above).
light = vtk.vtkLight()
light.SetLightTypeToHeadlight()
light.SetAmbientColor(1.0, 1.0, 1.0)
ren.AutomaticLightCreationOff()
ren.AddLight(light)
rw = vtk.vtkRenderWindow()
rw.SetOffScreenRendering(1)
rw.SetMultiSamples(0)
rw.AddRenderer(ren)
rw.SetSize(a.image, a.image)

cam = ren.GetActiveCamera()
ext = [(nx - 1) * spacing[0], (ny - 1) * spacing[1], (nz - 1) * spacing[2]]
c = [e / 2.0 for e in ext]
n = max(ext)
cam.SetFocalPoint(*c)
cam.SetPosition(c[0] + 1.6 * n, c[1] + 0.9 * n, c[2] + 1.2 * n)
cam.SetViewUp(0, 0, 1)
cam.SetViewAngle(30)
ren.ResetCamera()
ren.ResetCameraClippingRange()

cpu = []


def frame():
    t, c0 = time.perf_counter(), time.process_time()
    rw.Render()
    rw.WaitForCompletion()
    cpu.append(time.process_time() - c0)
    return time.perf_counter() - t


first = frame()
if a.png:
    w2i = vtk.vtkWindowToImageFilter(); w2i.SetInput(rw); w2i.ReadFrontBufferOff(); w2i.Update()
    wr = vtk.vtkPNGWriter(); wr.SetFileName(a.png); wr.SetInputConnection(w2i.GetOutputPort()); wr.Write()

meter = cpuload.CpuMeter()
step = 360.0 / a.frames
times = []
for i in range(a.frames):
    cam.Azimuth(step)
    ren.ResetCameraClippingRange()
    times.append(frame())

out = {
    "renderer": "vtk-" + a.mapper, "vtk": vtk.vtkVersion.GetVTKVersion(),
    "window": rw.GetClassName(),
    "mode": a.mode + ("+shade" if a.shade else ""),
    "volume_file": os.path.basename(a.volume) if a.volume else None, "field": a.field,
    "volume": [nx, ny, nz], "spacing": spacing,
    "dtype": str(vol.dtype), "tf": os.path.basename(a.tf), "tf_name": tf_name,
    "value_window": [lo, hi], "iso": a.iso,
    "image": [a.image, a.image], "sample_distance_vox": a.sample, "frames": a.frames,
    "first_s": round(first, 4),
    "median_s": round(statistics.median(times), 4),
    "mean_s": round(statistics.mean(times), 4),
    "min_s": round(min(times), 4), "max_s": round(max(times), 4),
    "cpu_median_s": round(statistics.median(cpu[1:]), 4), "cpu_first_s": round(cpu[0], 4),
    "times": [round(x, 4) for x in times],
    "others_cores_steal": meter.others_cores(),
    "loadavg_start": LOAD0, "loadavg_end": [round(x, 2) for x in os.getloadavg()],
    "mapper_threads": mapper.GetNumberOfThreads() if a.mapper == "fixed" else None,
    "read_s": round(t_read, 3), "png": a.png,
}
print(json.dumps(out))
