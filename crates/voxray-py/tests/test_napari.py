"""The napari reader, through npe2's API (no Qt): every format voxray reads,
the spacing as the layer's scale."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import write_nrrd

npe2 = pytest.importorskip("npe2")


def _manager():
    pm = npe2.PluginManager.instance()
    pm.discover()
    assert "voxray" in pm._manifests, "the voxray napari manifest is installed"
    return pm


def test_napari_opens_a_volume_with_its_spacing_as_scale(tmp_path):
    _manager()
    a = (np.arange(4 * 5 * 6) % 7).astype(np.uint16).reshape(4, 5, 6)
    p = write_nrrd(tmp_path / "scan.nrrd", a, (0.5, 0.75, 2.0))
    layers = npe2.read([str(p)], stack=False, plugin_name="voxray")
    assert len(layers) == 1
    data, meta, kind = layers[0]
    assert kind == "image"
    assert np.array_equal(np.asarray(data), a)
    assert tuple(meta["scale"]) == (2.0, 0.75, 0.5)  # (z, y, x), as napari orders axes
    assert meta["name"] == "scan"


def test_napari_declines_what_voxray_cannot_read(tmp_path):
    pm = _manager()
    t = tmp_path / "notes.txt"
    t.write_text("hello")
    from voxray._napari import get_reader

    assert get_reader(str(t)) is None
    assert get_reader([str(t), str(t)]) is None
    readers = [r.plugin_name for r in pm.iter_compatible_readers([str(t)])]
    assert "voxray" in readers or readers == []  # a pattern match, then the hook declines


def test_napari_reads_the_shared_volumes(shared_data):
    _manager()
    for name in ["bucky.nrrd"]:
        p = shared_data / "volumes" / name
        (data, meta, kind), = npe2.read([str(p)], stack=False, plugin_name="voxray")
        assert data.shape == (32, 32, 32) and kind == "image"
    pvm = shared_data / "originals" / "bucky" / "bucky.pvm"
    (data, meta, _), = npe2.read([str(pvm)], stack=False, plugin_name="voxray")
    assert data.shape == (32, 32, 32)
