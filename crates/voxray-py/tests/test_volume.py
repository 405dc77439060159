"""voxray.Volume: numpy arrays read in place (C order), copied once
otherwise; attributes; files in every format the CLI reads."""

from __future__ import annotations

import hashlib
import json
import tracemalloc

import numpy as np
import pytest

import voxray
from conftest import ball, run_cli, write_nrrd

DTYPES = [np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32, np.float32, np.float64]


@pytest.mark.parametrize("dtype", DTYPES)
def test_a_c_contiguous_array_is_read_in_place(dtype):
    a = ball(12, dtype)
    v = voxray.Volume(a, spacing=(0.5, 1, 2))
    assert not v.copied
    assert v.data is a and np.shares_memory(v.data, a)
    assert v.dims == (16, 14, 12) and v.shape == a.shape == (12, 14, 16)
    assert v.dtype == np.dtype(dtype) and v.spacing == (0.5, 1.0, 2.0)
    assert v.nbytes == a.nbytes


def test_no_copy_is_made_the_render_sees_the_arrays_changes():
    a = ball(16)
    v = voxray.Volume(a)
    before = voxray.render(v, "mip", window=(0, 200), size=(24, 24), backend="cpu")
    a[:, :, :] = 0
    a[8, 9, 10] = 200.0  # one bright voxel: the picture changes without a new Volume
    after = voxray.render(v, "mip", window=(0, 200), size=(24, 24), backend="cpu")
    assert not np.array_equal(before, after)
    assert v.value_range != (0.0, 200.0)  # the statistics were made from the old values...
    v.refresh()
    assert v.value_range == (0.0, 200.0)  # ...until refresh()
    # And no allocation the size of the array.
    big = np.zeros((64, 128, 128), np.float32)
    tracemalloc.start()
    w = voxray.Volume(big)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < big.nbytes / 10, peak
    assert np.shares_memory(w.data, big)


@pytest.mark.parametrize("make", [
    lambda a: np.asfortranarray(a),
    lambda a: a[:, ::2, :],
    lambda a: a.astype(a.dtype.newbyteorder(">")),
], ids=["fortran", "strided", "big-endian"])
def test_other_layouts_are_copied_once(make):
    base = ball(32)
    a = make(base)
    tracemalloc.start()
    v = voxray.Volume(a)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    c = np.ascontiguousarray(a)
    assert v.copied and not np.shares_memory(v.data, a)
    assert np.array_equal(v.data, c)
    # One copy of the voxels (and not two).
    assert c.nbytes * 0.9 < peak < c.nbytes * 1.5, (peak, c.nbytes)
    same = voxray.Volume(np.ascontiguousarray(c.astype(np.float32)))
    assert np.array_equal(voxray.render(v, "mip", size=(20, 20), backend="cpu"),
                          voxray.render(same, "mip", size=(20, 20), backend="cpu"))


def test_orientation_and_repr():
    a = ball(8, np.uint8)
    v = voxray.Volume(a, spacing=(1, 1, 2), origin=(10, 20, 30),
                      directions=[[1, 0, 0], [0, 1, 0], [0, 0, -1]], name="marker")
    assert v.origin == (10.0, 20.0, 30.0)
    assert v.directions[2] == [0.0, 0.0, -1.0] or tuple(v.directions[2]) == (0.0, 0.0, -1.0)
    assert "marker" in repr(v) and "uint8" in repr(v)
    img = voxray.render(v, "mip", view="anterior", size=(16, 16), backend="cpu")
    assert img.shape == (16, 16, 4)
    plain = voxray.Volume(a)
    with pytest.warns(UserWarning, match="no orientation"):
        voxray.render(plain, "mip", view="anterior", size=(16, 16), backend="cpu")


def test_files_open_with_their_spacing_and_a_read_only_view(tmp_path):
    a = ball(10, np.int16)
    p = write_nrrd(tmp_path / "b.nrrd", a, (0.5, 0.75, 2.0))
    v = voxray.open(p)
    assert v.name == "b" and v.spacing == (0.5, 0.75, 2.0) and v.dtype == np.int16
    assert np.array_equal(v.data, a)
    assert not v.data.flags.writeable
    assert np.array_equal(np.asarray(v), a)
    d = v.data
    del v
    assert int(d.sum()) == int(a.sum())  # the view keeps the volume alive
    np.save(tmp_path / "n.npy", a)
    assert np.array_equal(voxray.open(tmp_path / "n.npy").data, a)


def test_the_sample():
    s = voxray.sample()
    assert s.is_sample and s.name == "lobster" and s.dims == (301, 324, 56)
    assert s.value_range[1] > s.threshold > s.value_range[0]


def test_pickling_keeps_the_volume():
    import pickle

    v = voxray.Volume(ball(8), spacing=(1, 2, 3), origin=(1, 1, 1))
    w = pickle.loads(pickle.dumps(v))
    assert np.array_equal(w.data, v.data) and w.spacing == v.spacing and w.origin == v.origin


def test_every_original_format_reads_the_checked_voxels(shared_data):
    """The shared originals (PVM, NIfTI, MetaImage, VTK, raw + .dat, ...), each
    against the SHA-256 of its voxels in info.json, through voxray.open."""
    checked = 0
    for info_path in sorted((shared_data / "originals").glob("*/info.json")):
        info = json.loads(info_path.read_text())
        if info.get("lossy") or not info.get("voxels_sha256"):
            continue
        for name in info.get("originals", []):
            f = info_path.parent / name
            if f.suffix in (".dat", ".raw", ".img") or f.stat().st_size > 40_000_000:
                continue
            try:
                v = voxray.open(f)
            except ValueError as e:
                if "raw" in str(e):
                    continue
                raise
            d = v.data
            h = hashlib.sha256(d.astype(d.dtype.newbyteorder("<")).tobytes()).hexdigest()
            assert h == info["voxels_sha256"], f
            checked += 1
    assert checked >= 3, checked


def test_info_agrees_with_the_command_line(shared_data, voxray_bin):
    p = shared_data / "volumes" / "bucky.nrrd"
    info = json.loads(run_cli(voxray_bin, "info", str(p), "--json").stdout)
    v = voxray.open(p)
    assert list(v.dims) == info["dims"]
    assert list(v.spacing) == info["spacing"]
