"""voxray.TransferFunction: presets, ParaView JSON both ways, points, matplotlib."""

from __future__ import annotations

import json

import numpy as np
import pytest

import voxray
from conftest import run_cli

TF = voxray.TransferFunction


def test_presets_are_the_command_lines(voxray_bin):
    listed = [line.split()[0] for line in run_cli(voxray_bin, "tf", "list").stdout.splitlines() if line.strip()]
    assert TF.presets() == listed
    bone = TF.preset("ct-bone")
    assert bone.name == "ct-bone" and len(bone.colors) >= 2 and len(bone.opacity) >= 2
    assert "bone" in TF.describe("ct-bone")
    with pytest.raises(ValueError, match="no-such"):
        TF.preset("no-such")
    assert bone.table().shape == (256, 4)


def test_paraview_round_trip(tmp_path, voxray_bin):
    bone = TF.preset("ct-bone")
    d = bone.to_paraview(window=(-1000, 2000))
    assert d["Name"] == "ct-bone" and d["RGBPoints"][0] == -1000
    back = TF.from_paraview(d)
    assert np.allclose(back.table(), bone.table(), atol=1e-5)
    p = tmp_path / "bone.json"
    bone.to_paraview(p, window=(0, 1))
    assert np.allclose(TF.from_paraview(p).table(), bone.table(), atol=1e-5)
    # What `voxray tf export` writes reads back the same.
    run_cli(voxray_bin, "tf", "export", "viridis", "-o", str(tmp_path / "v.json"), "--window", "0:100")
    assert np.allclose(TF.from_paraview(tmp_path / "v.json").table(), TF.preset("viridis").table(), atol=1e-5)
    assert TF.from_paraview(json.loads((tmp_path / "v.json").read_text())) == TF.from_paraview(tmp_path / "v.json")
    with pytest.raises(ValueError, match="RGBPoints"):
        TF.from_paraview({"Name": "x"})
    with pytest.raises(FileNotFoundError):
        TF.from_paraview(tmp_path / "missing.json")


def test_points_and_renders_with_objects(ball_volume):
    ramp = TF.from_points([(0, 0, 0, 0), (1, 1, 1, 1)], [(0, 0), (1, 1)], name="ramp")
    grey = TF.preset("grey")
    assert np.allclose(ramp.table(), grey.table())
    a = voxray.render(ball_volume, tf=ramp, size=(24, 24), backend="cpu")
    b = voxray.render(ball_volume, tf="grey", size=(24, 24), backend="cpu")
    assert np.array_equal(a, b)
    data = TF.from_points([(0, 1, 0, 0), (100, 0, 0, 1)], [(0, 0, 0.5, 0), (100, 1)], window=(0, 100))
    assert data.colors[-1][0] == 1.0
    with pytest.raises(ValueError, match="colour point"):
        TF.from_points([(0, 1, 0)], [(0, 1)])


def test_matplotlib_colormaps(ball_volume):
    pytest.importorskip("matplotlib")
    magma = TF.from_matplotlib("magma", n=16)
    assert magma.name == "magma" and len(magma.colors) == 16
    import matplotlib

    assert TF.from_matplotlib(matplotlib.colormaps["magma"], n=16) == magma
    # tf= takes a colormap's name where it is no preset.
    a = voxray.render(ball_volume, tf="magma", size=(20, 20), backend="cpu")
    b = voxray.render(ball_volume, tf=TF.from_matplotlib("magma"), size=(20, 20), backend="cpu")
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="no colormap"):
        TF.from_matplotlib("no-such-map")
