#!/usr/bin/env python3
"""Reading speed: voxray's readers against the reference Python readers, side
by side in one run, on the same files.

Each format's file is written from one volume (default: the shared bonsai,
256³) by that format's reference library, then read by it and by voxray
(`voxray info FILE --json --timing N`, which times the read alone, in
process, as the Python side does). Both sides: one warm-up read, then the
fastest of N (on a shared machine the minimum is the figure least disturbed
by other work; the medians are in the JSON too). Prints a Markdown table and
writes JSON beside it.

  python3 scripts/bench_readers.py [--voxray PATH] [--volume FILE.nrrd] [--repeat 5] [--out DIR]

Needs numpy, nibabel, SimpleITK, pydicom, tifffile, zarr, vtk (pip install).
"""
import argparse, json, os, statistics, subprocess, sys, tempfile, time
from pathlib import Path

import numpy as np


def times_ms(fn, repeat):
    fn()  # warm the page cache and the library
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return min(times), statistics.median(times)


def voxray_ms(voxray, path, repeat, extra=()):
    subprocess.run([voxray, "info", str(path), *extra, "--json"], check=True, capture_output=True)
    out = subprocess.run([voxray, "info", str(path), *extra, "--json", "--timing", str(repeat)],
                         check=True, capture_output=True, text=True, encoding="utf-8").stdout
    info = json.loads(out)
    return info["read_min_ms"], info["read_ms"], info["dims"], info["type"]


def load_source(path):
    import SimpleITK as sitk
    img = sitk.ReadImage(str(path))
    return sitk.GetArrayFromImage(img), img.GetSpacing()  # (z, y, x)


def make_files(vol, spacing, out):
    """Writes the volume in each format with its reference library; yields
    (format, file, reference reader name, read function)."""
    import nibabel as nib
    import SimpleITK as sitk
    import tifffile
    import vtk
    from vtk.util import numpy_support

    zyx = np.ascontiguousarray(vol)
    xyz = zyx.transpose(2, 1, 0)
    aff = np.diag([*spacing, 1.0])

    p = out / "v.nii"
    nib.save(nib.Nifti1Image(xyz, aff), p)
    # mmap=False: nibabel would otherwise map the file and read nothing; both
    # sides are timed until the voxels are in memory.
    yield "NIfTI .nii", p, "nibabel", lambda: np.asanyarray(nib.load(p, mmap=False).dataobj)
    p = out / "v.nii.gz"
    nib.save(nib.Nifti1Image(xyz, aff), p)
    yield "NIfTI .nii.gz", p, "nibabel", lambda: np.asanyarray(nib.load(p).dataobj)

    img = sitk.GetImageFromArray(zyx)
    img.SetSpacing(spacing)
    for name, comp in [("v.mha", False), ("vz.mha", True)]:
        p = out / name
        sitk.WriteImage(img, str(p), useCompression=comp)
        label = "MetaImage .mha" + (" (zlib)" if comp else "")
        yield label, p, "SimpleITK", (lambda p=p: sitk.GetArrayFromImage(sitk.ReadImage(str(p))))
    p = out / "v.nrrd"
    sitk.WriteImage(img, str(p), useCompression=True)
    yield "NRRD (gzip)", p, "SimpleITK", lambda: sitk.GetArrayFromImage(sitk.ReadImage(str(p)))

    # DICOM: a CT-like int16 series, one file per slice.
    d = out / "dicom"
    d.mkdir(exist_ok=True)
    ct = (zyx.astype(np.int16) * 4 - 1024).astype(np.int16)
    series = sitk.GetImageFromArray(ct)
    series.SetSpacing(spacing)
    writer = sitk.ImageFileWriter()
    writer.KeepOriginalImageUIDOn()
    uid = "1.2.826.0.1.3680043.8.498.1"
    for k in range(ct.shape[0]):
        s = series[:, :, k]
        s.SetMetaData("0020|000e", uid)
        s.SetMetaData("0020|0032", "\\".join(map(str, series.TransformIndexToPhysicalPoint((0, 0, k)))))
        s.SetMetaData("0020|0013", str(k))
        s.SetMetaData("0008|0060", "CT")
        s.SetMetaData("0020|0037", "1\\0\\0\\0\\1\\0")
        writer.SetFileName(str(d / f"slice{k:04d}.dcm"))
        writer.Execute(s)

    def read_dicom():
        r = sitk.ImageSeriesReader()
        r.SetFileNames(r.GetGDCMSeriesFileNames(str(d)))
        return sitk.GetArrayFromImage(r.Execute())
    yield "DICOM series (int16)", d, "SimpleITK", read_dicom

    for name, comp in [("v.tif", None), ("vz.tif", "zlib")]:
        p = out / name
        tifffile.imwrite(p, zyx, compression=comp)
        label = "TIFF stack" + (" (deflate)" if comp else "")
        yield label, p, "tifffile", (lambda p=p: tifffile.imread(p))

    p = out / "v.npy"
    np.save(p, zyx)
    yield "NumPy .npy", p, "numpy", lambda: np.load(p)

    image = vtk.vtkImageData()
    image.SetDimensions(*xyz.shape)
    image.SetSpacing(*spacing)
    arr = numpy_support.numpy_to_vtk(zyx.ravel(), deep=True)
    arr.SetName("scalars")
    image.GetPointData().SetScalars(arr)
    p = out / "v.vti"
    w = vtk.vtkXMLImageDataWriter()
    w.SetFileName(str(p))
    w.SetInputData(image)
    w.SetCompressorTypeToZLib()
    w.Write()

    def read_vti():
        r = vtk.vtkXMLImageDataReader()
        r.SetFileName(str(p))
        r.Update()
        return numpy_support.vtk_to_numpy(r.GetOutput().GetPointData().GetScalars())
    yield "VTK .vti (zlib)", p, "VTK", read_vti
    p2 = out / "v.vtk"
    w = vtk.vtkStructuredPointsWriter()
    w.SetFileName(str(p2))
    w.SetInputData(image)
    w.SetFileTypeToBinary()
    w.Write()

    def read_vtk():
        r = vtk.vtkStructuredPointsReader()
        r.SetFileName(str(p2))
        r.Update()
        return numpy_support.vtk_to_numpy(r.GetOutput().GetPointData().GetScalars())
    yield "VTK legacy .vtk", p2, "VTK", read_vtk

    import zarr
    p = out / "v.ome.zarr"
    try:
        from ome_zarr.io import parse_url
        from ome_zarr.writer import write_image
        import shutil
        shutil.rmtree(p, ignore_errors=True)  # ome-zarr-py refuses to overwrite
        store = parse_url(str(p), mode="w").store
        root = zarr.group(store=store)
        write_image(zyx, root, axes="zyx", scaler=None,
                    coordinate_transformations=[[{"type": "scale", "scale": [spacing[2], spacing[1], spacing[0]]}]],
                    storage_options=dict(chunks=(64, 64, 64)))
        attrs = dict(zarr.open_group(str(p), mode="r").attrs)
        ms = (attrs.get("ome") or attrs)["multiscales"][0]
        level0 = p / ms["datasets"][0]["path"]
        arr = zarr.open_array(str(level0), mode="r")
        codecs = getattr(arr.metadata, "codecs", None) or [getattr(arr.metadata, "compressor", None)]
        label = "OME-Zarr " + str(ms.get("version", attrs.get("ome", {}).get("version", ""))) + \
            " (" + ", ".join(type(c).__name__ for c in codecs if c is not None) + ")"
        yield label, p, "zarr-python", lambda: zarr.open_array(str(level0), mode="r")[:]
    except Exception as e:  # ome-zarr-py's API moves between releases
        print(f"OME-Zarr skipped: {e}", file=sys.stderr)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--voxray", default=None)
    ap.add_argument("--volume", default=None)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    root = Path(__file__).resolve().parent.parent
    voxray = a.voxray or os.environ.get("VOXRAY_BIN") or str(root / "target/release/voxray")
    shared = Path(os.environ.get("VOXRAY_SHARED_DATA", root.parent / "shared/data"))
    src = Path(a.volume) if a.volume else shared / "volumes/bonsai.nrrd"
    vol, spacing = load_source(src)
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="voxray-readers-"))
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for fmt, path, ref, read in make_files(vol, spacing, out):
        ref_ms, ref_med = times_ms(read, a.repeat)
        vx_ms, vx_med, dims, ty = voxray_ms(voxray, path, a.repeat)
        rows.append(dict(format=fmt, reference=ref, reference_ms=round(ref_ms, 2),
                         voxray_ms=round(vx_ms, 2), ratio=round(ref_ms / vx_ms, 2), dims=dims, type=ty,
                         reference_median_ms=round(ref_med, 2), voxray_median_ms=round(vx_med, 2)))
        print(f"{fmt:24} {ref:12} {ref_ms:9.1f} ms   voxray {vx_ms:9.1f} ms   {ref_ms / vx_ms:5.2f}×", file=sys.stderr)
    print(f"| format | file | reference | reference ms | voxray ms | reference / voxray |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['format']} | {'×'.join(map(str, r['dims']))} {r['type']} | {r['reference']} | "
              f"{r['reference_ms']:.1f} | {r['voxray_ms']:.1f} | {r['ratio']:.2f}× |")
    (out / "bench_readers.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
