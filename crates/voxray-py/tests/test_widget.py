"""voxray.Widget without a browser: drags turn the picture, the controls are
traits (`w.mode = "mip"` re-renders), `w.settings` round-trips, moving
frames are smaller and the full frame follows."""

from __future__ import annotations

import io

import numpy as np
import pytest

pytest.importorskip("anywidget")

import voxray
from voxray.widget import Widget


def _picture(w):
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(w.frame)))


def test_a_drag_turns_the_volume_and_the_full_frame_follows(ball_volume):
    w = Widget(ball_volume, backend="cpu", size=(96, 80))
    assert w.frame[:4] == b"\x89PNG" and w.quality == "full" and w.frame_id == 1
    first = _picture(w)
    assert first.shape == (80, 96, 4)
    sent = []
    w.send = lambda msg, buffers=None: sent.append(msg)
    w._on_msg(w, {"type": "drag", "x0": 48, "y0": 40, "x1": 70, "y1": 40, "width": 96, "height": 80}, [])
    assert w.quality == "preview" and sent[-1] == {"type": "ack", "of": "drag"}
    assert w.frame_id == 2
    w._on_msg(w, {"type": "end"}, [])
    assert w.quality == "full" and w.frame_id == 3
    turned = _picture(w)
    assert turned.shape == first.shape and not np.array_equal(turned, first)
    w._on_msg(w, {"type": "zoom", "factor": 1.5}, [])
    w._on_msg(w, {"type": "end"}, [])
    assert w.settings["camera"].half_height < voxray.Arcball(ball_volume).camera.half_height


def test_preview_frames_are_smaller_when_frames_are_slow(ball_volume):
    w = Widget(ball_volume, backend="cpu", size=(200, 200))
    w._full_ms = 70.0 * 16  # as if a full frame took 16× the aim
    assert w._frame_size(preview=True) == (50, 50)
    assert w._options(preview=True)["step"] == 2 * w.step


def test_controls_are_traits_that_re_render(ball_volume):
    w = Widget(ball_volume, backend="cpu", size=(64, 64), iso=50)
    composite = w.frame
    w.mode = "mip"
    assert w.frame_id == 2 and w.frame != composite and w.error == ""
    w.window = [0, 50]
    w.step = 1.0
    w.tf = "hot-metal"
    assert w.frame_id == 5
    s = w.settings
    assert s["mode"] == "mip" and s["window"] == (0, 50) and s["tf"] == "hot-metal" and s["step"] == 1.0
    assert "iso" not in s  # kept, but passed only where it acts
    w.mode = "iso"
    assert w.settings["iso"] == 50 and w.window is None
    with pytest.raises(Exception, match="mode"):
        w.mode = "hologram"
    w.settings = {"mode": "composite", "shade": True, "tf": voxray.TransferFunction.preset("ct-bone")}
    assert w.mode == "composite" and w.shade and w.tf == "ct-bone"
    img = voxray.render(ball_volume, "composite", shade=True, tf="ct-bone", size=(64, 64), step=w.step,
                        camera=w.camera, backend="cpu")
    assert np.array_equal(_picture(w), np.asarray(img))


def test_errors_show_in_the_widget_and_keep_the_frame(ball_volume):
    w = Widget(ball_volume, backend="cpu", size=(32, 32))
    good = w.frame
    w.window = [5, 1]
    assert "--window" in w.error and w.frame == good


def test_the_sample_opens_with_its_preset():
    w = Widget(voxray.sample(), backend="cpu", size=(48, 48))
    assert w.tf != "" and w.error == ""
