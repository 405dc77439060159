"""voxray.Widget: turn a volume by hand in a notebook (anywidget).

Frames are rendered in the kernel (on the GPU where there is one, else the
CPU) and sent to the page as PNG (JPEG while moving, where Pillow is
installed). A drag turns the volume with the viewer's arcball, the wheel
zooms; while the view moves the frames are smaller (sized so one takes about
70 ms) at twice the step, and the full frame follows when it stops, as in
``voxray view``.
"""

from __future__ import annotations

import io
import math
import pathlib
import time
from typing import Any, Dict, Optional

import anywidget
import traitlets

from . import Arcball, Renderer, TransferFunction, _volume, option_acts, sample_preset

MODES = ["composite", "mip", "minip", "xray", "iso"]
_VIEW = ("azimuth", "elevation", "zoom", "projection", "fov", "view")
_CONTROLS = ("mode", "tf", "window", "step", "shade")
#: A frame while the view moves takes about this long (the viewer's aim).
PREVIEW_MS = 70.0


def _jpeg(image) -> Optional[bytes]:
    try:
        from PIL import Image as PILImage
    except ImportError:
        return None
    import numpy as np

    buf = io.BytesIO()
    PILImage.fromarray(np.ascontiguousarray(np.asarray(image)[..., :3])).save(buf, "JPEG", quality=80)
    return buf.getvalue()


def _size(size: Any):
    """(width, height) from what render's size= takes (and one number for a square)."""
    if isinstance(size, int):
        return size, size
    if isinstance(size, str):
        w, _, h = size.lower().partition("x")
        return int(w), int(h)
    w, h = size
    return int(w), int(h)


class Widget(anywidget.AnyWidget):
    """Widget(volume, backend="auto", size=(512, 512), **render_options)

    An interactive view of ``volume``: drag to turn it, the wheel to zoom,
    controls for the mode, window, step, transfer-function preset and
    shading. The controls are traits, readable and writable from Python
    (``w.mode = "mip"`` re-renders); ``w.settings`` gives every setting as
    ``voxray.render`` options, and takes a dict of them. Other render options
    (iso, clip_range, background, ...) are kept and passed to every frame
    where they act.
    """

    _esm = pathlib.Path(__file__).with_name("widget.js")
    _css = pathlib.Path(__file__).with_name("widget.css")

    # The controls.
    mode = traitlets.Unicode("composite").tag(sync=True)
    tf = traitlets.Unicode("").tag(sync=True)
    window = traitlets.List(None, allow_none=True, minlen=2, maxlen=2).tag(sync=True)
    step = traitlets.Float(0.5).tag(sync=True)
    shade = traitlets.Bool(False).tag(sync=True)
    # What the page shows.
    width = traitlets.Int(512).tag(sync=True)
    height = traitlets.Int(512).tag(sync=True)
    frame = traitlets.Bytes(b"").tag(sync=True)
    frame_format = traitlets.Unicode("image/png").tag(sync=True)
    frame_id = traitlets.Int(0).tag(sync=True)
    quality = traitlets.Unicode("full").tag(sync=True)
    render_ms = traitlets.Float(0.0).tag(sync=True)
    error = traitlets.Unicode("").tag(sync=True)
    modes = traitlets.List(MODES).tag(sync=True)
    presets = traitlets.List([]).tag(sync=True)
    window_bounds = traitlets.List([0.0, 1.0]).tag(sync=True)

    def __init__(self, volume: Any, backend: Optional[str] = None, size: Any = (512, 512), **options: Any):
        volume = _volume(volume)
        self._volume = volume
        self._renderer = Renderer(volume, backend=backend)
        start = dict(options)
        if volume.is_sample:
            # The sample opens with its gallery preset, as `voxray view` does.
            preset = sample_preset(start.get("mode")) or {}
            for k, v in preset.items():
                if v is not None and k not in start and (k in _CONTROLS or k in _VIEW or k in ("background",)):
                    start[k] = v
        view = {k: start.pop(k) for k in _VIEW if k in start}
        self._view = view
        self._arcball = Arcball(volume, **view)
        w, h = _size(size)
        self._tf_object: Optional[TransferFunction] = None
        tf = start.pop("tf", None)
        tf_name = ""
        if isinstance(tf, TransferFunction):
            self._tf_object, tf_name = tf, tf.name
        elif tf is not None:
            tf_name = str(tf)
        lo, hi = volume.value_range
        self._quiet = True
        super().__init__(
            mode=start.pop("mode", "composite"),
            tf=tf_name,
            window=list(start.pop("window")) if start.get("window") is not None else None,
            step=float(start.pop("step", 0.5)),
            shade=bool(start.pop("shade", False)),
            width=int(w),
            height=int(h),
            presets=[""] + TransferFunction.presets() + ([tf_name] if self._tf_object else []),
            window_bounds=[float(lo), float(hi if hi > lo else lo + 1)],
        )
        start.pop("window", None)
        self._extra: Dict[str, Any] = start
        self._full_ms = 0.0
        self._quiet = False
        self.on_msg(self._on_msg)
        self._update_bounds()
        self._render()

    # -- settings ---------------------------------------------------------
    @property
    def volume(self):
        return self._volume

    @property
    def camera(self):
        """The camera the next frame is seen through (a voxray.Camera)."""
        return self._arcball.camera

    @property
    def settings(self) -> Dict[str, Any]:
        """Every setting, as ``voxray.render`` options (the camera included)."""
        return self._options(preview=False)

    @settings.setter
    def settings(self, values: Dict[str, Any]) -> None:
        values = dict(values)
        self._quiet = True
        try:
            for k in _CONTROLS:
                if k in values:
                    v = values.pop(k)
                    if k == "tf":
                        self._set_tf(v)
                    elif k == "window":
                        self.window = None if v is None else [float(v[0]), float(v[1])]
                    else:
                        setattr(self, k, v)
            view = {k: values.pop(k) for k in _VIEW if k in values}
            if view:
                self._view = view
                self._arcball = Arcball(self._volume, **view)
            if "size" in values:
                self.width, self.height = _size(values.pop("size"))
            values.pop("camera", None)
            self._extra.update(values)
        finally:
            self._quiet = False
        self._update_bounds()
        self._render()

    def _set_tf(self, tf: Any) -> None:
        if isinstance(tf, TransferFunction):
            self._tf_object = tf
            if tf.name not in self.presets:
                self.presets = self.presets + [tf.name]
            self.tf = tf.name
        else:
            self._tf_object = None
            self.tf = "" if tf is None else str(tf)

    def _options(self, preview: bool) -> Dict[str, Any]:
        o: Dict[str, Any] = dict(self._extra)
        o["mode"] = self.mode
        o["step"] = self.step * (2.0 if preview else 1.0)
        if self.window is not None:
            o["window"] = (float(self.window[0]), float(self.window[1]))
        if self.tf:
            o["tf"] = self._tf_object if (self._tf_object is not None and self.tf == self._tf_object.name) else self.tf
        if self.shade:
            o["shade"] = True
        o = {k: v for k, v in o.items() if option_acts(k, self.mode, self.shade and self.mode == "composite")}
        o["size"] = self._frame_size(preview)
        o["camera"] = self._arcball.camera
        return o

    def _frame_size(self, preview: bool):
        w, h = self.width, self.height
        if not preview or self._full_ms <= 0:
            return (w, h)
        share = min(1.0, max(0.2, math.sqrt(PREVIEW_MS / max(self._full_ms, 1e-3))))
        return (max(16, round(w * share)), max(16, round(h * share)))

    def _update_bounds(self) -> None:
        lo, hi = self._volume.value_range
        if hi <= lo:
            hi = lo + 1
        if self.mode == "xray":
            # The line integral: up to the value range's top over the longest ray.
            dims = self._volume.dims
            hi = max(abs(lo), abs(hi)) * math.sqrt(sum(d * d for d in dims))
            lo = 0.0
        self.window_bounds = [float(lo), float(hi)]

    # -- rendering ----------------------------------------------------------
    def _render(self, preview: bool = False) -> None:
        t0 = time.perf_counter()
        try:
            image = self._renderer.render(**self._options(preview))
        except Exception as e:  # shown in the widget; the last good frame stays
            self.error = str(e)
            return
        ms = (time.perf_counter() - t0) * 1e3
        data, fmt = None, "image/png"
        if preview:
            data = _jpeg(image)
            fmt = "image/jpeg" if data is not None else fmt
        if data is None:
            from . import encode_png

            data = encode_png(image, "fast" if preview else "default")
        if not preview:
            self._full_ms = ms
        self.error = ""
        self.render_ms = ms
        self.quality = "preview" if preview else "full"
        self.frame_format = fmt
        self.frame = data
        self.frame_id += 1

    def refresh(self) -> None:
        """Renders the full frame again."""
        self._render()

    @traitlets.validate("mode")
    def _valid_mode(self, proposal):
        if proposal["value"] not in MODES:
            raise traitlets.TraitError(f"mode must be one of {', '.join(MODES)}, got {proposal['value']!r}")
        return proposal["value"]

    @traitlets.observe("mode", "tf", "window", "step", "shade", "width", "height")
    def _changed(self, change) -> None:
        if self._quiet:
            return
        if change["name"] == "mode":
            # Each mode's window means something else (xray: the line integral).
            self._quiet = True
            self.window = None
            self._quiet = False
            self._update_bounds()
        if change["name"] == "tf" and self._tf_object is not None and change["new"] != self._tf_object.name:
            self._tf_object = None
        self._render()

    def _on_msg(self, _widget, content, _buffers) -> None:
        kind = content.get("type") if isinstance(content, dict) else None
        try:
            if kind == "drag":
                turned = self._arcball.drag(
                    float(content["x0"]), float(content["y0"]), float(content["x1"]), float(content["y1"]),
                    float(content["width"]), float(content["height"]),
                )
                if turned:
                    self._render(preview=True)
            elif kind == "zoom":
                self._arcball.zoom_by(float(content["factor"]))
                self._render(preview=True)
            elif kind == "pan":
                self._arcball.pan(float(content["dx"]), float(content["dy"]), float(content["height"]))
                self._render(preview=True)
            elif kind == "end":
                self._render(preview=False)
            elif kind == "reset":
                self._arcball = Arcball(self._volume, **self._view)
                self._render(preview=False)
        finally:
            # The page sends the next move once this one is answered.
            self.send({"type": "ack", "of": kind})

    # Drive the widget from Python (tests, scripts) as the page does.
    def drag(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Turns the volume as a drag from (x0, y0) to (x1, y1) (pixels) on the picture would."""
        self._on_msg(self, {"type": "drag", "x0": x0, "y0": y0, "x1": x1, "y1": y1,
                            "width": self.width, "height": self.height}, [])
        self._on_msg(self, {"type": "end"}, [])
