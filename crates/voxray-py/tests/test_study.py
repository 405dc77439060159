"""voxray.study and voxray.gallery: the command line's study and gallery,
their results as Python objects."""

from __future__ import annotations

import numpy as np
import pytest

import voxray
from conftest import ball


def test_a_quick_study_reports_its_results(tmp_path):
    v = voxray.Volume(ball(20), name="ball")
    r = voxray.study(v, tmp_path / "study", mode="mip", quick=True, steps=[0.5, 2], native=32, frames=1,
                     gpu=False, backend="cpu")
    assert r["report"].name == "report.html" and r["report"].is_file()
    assert r["narrative"] and all(isinstance(p, str) for p in r["narrative"])
    # results.json's content, as Python values.
    assert r["volume"] == "ball" and r["mode"] == "mip" and r["native"] == 32 and r["gpu"] is None
    steps = sorted({m["step"] for m in r["measurements"]})
    assert steps == [0.5, 2.0] and all(m["backend"] == "cpu" for m in r["measurements"])
    assert all(m["median_ms"] > 0 and 0 < m["ssim"] <= 1 for m in r["measurements"])
    assert (r["report"].parent / r["measurements"][0]["files"]["image"]).is_file()
    with pytest.raises(ValueError, match="step"):
        voxray.study(v, tmp_path / "bad", mode="mip", quick=True, steps=[0], native=32, gpu=False)
    with pytest.raises(TypeError, match="steps"):
        voxray.study(v, tmp_path / "bad", mode="mip", steps="fast")
    with pytest.raises(ValueError, match="native"):
        voxray.study(v, tmp_path / "bad", mode="mip", native=-1)
    with pytest.raises(ValueError, match="--mode"):
        voxray.study(v, tmp_path / "bad", mode="hologram")


def test_a_gallery_of_arrays_and_the_sample(tmp_path):
    v = voxray.Volume((ball(16) * 2).astype(np.uint8), name="blob")
    r = voxray.gallery([v], tmp_path / "g", size=32, sample=True)
    assert r["index"].is_file()
    names = {s["volume"] for s in r["shots"]}
    assert names == {"lobster", "blob"}, names
    assert all((r["index"].parent / s["file"]).is_file() for s in r["shots"])
    # A volume without presets gets the default renders, the sample its stored ones.
    assert any(s["preset"] for s in r["shots"] if s["volume"] == "lobster")
    assert not any(s["preset"] for s in r["shots"] if s["volume"] == "blob")
    with pytest.raises(ValueError, match="--size"):
        voxray.gallery([v], tmp_path / "g2", size=8)
    # Options of the wrong type name themselves (not pyo3's conversion message).
    with pytest.raises(TypeError, match="sample"):
        voxray.gallery([v], tmp_path / "g3", sample="yes")
    with pytest.raises(ValueError, match="size"):
        voxray.gallery([v], tmp_path / "g3", size=-5)
    with pytest.raises(TypeError, match="gallery"):
        voxray.gallery([v], tmp_path / "g3", colour="red")
    with pytest.raises(TypeError, match="paths or voxray.Volume"):
        voxray.gallery([3], tmp_path / "g3")
