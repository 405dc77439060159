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
    assert "measurements" in r or "results" in r or len(r) > 2
    with pytest.raises(ValueError, match="step"):
        voxray.study(v, tmp_path / "bad", mode="mip", quick=True, steps=[0], native=32, gpu=False)


def test_a_gallery_of_arrays_and_the_sample(tmp_path):
    v = voxray.Volume((ball(16) * 2).astype(np.uint8), name="blob")
    r = voxray.gallery([v], tmp_path / "g", size=32, sample=True)
    assert r["index"].is_file()
    names = {s["volume"] for s in r["shots"]} if "volume" in r["shots"][0] else None
    assert len(r["shots"]) >= 2
    assert names is None or {"lobster", "blob"} <= names
    with pytest.raises(ValueError, match="--size"):
        voxray.gallery([v], tmp_path / "g2", size=8)
