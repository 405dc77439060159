"""voxray: a fast and correct volume renderer for scalar 3-D data, on numpy.

Volumes are numpy arrays indexed (z, y, x) (read in place when C-contiguous)
or files in any format the ``voxray`` command line reads; pictures come back
as (H, W, 4) arrays. Every render option is the command line's, under the
same name (``voxray render --help``), and is checked by the same code::

    import voxray
    volume = voxray.sample()                       # or voxray.open("ct.nrrd"), voxray.Volume(array)
    image = voxray.render(volume, mode="mip", azimuth=30, size=(640, 480))
    image.save("mip.png")                          # an (480, 640, 4) uint8 numpy array

``voxray.Renderer`` keeps a volume uploaded for many frames; ``voxray.Widget``
turns it by hand in a notebook; ``voxray.TransferFunction`` holds colour and
opacity (presets, ParaView JSON, points, matplotlib colormaps).
"""

from __future__ import annotations

import os
from typing import Any, Dict, Optional

import numpy as np

from . import _voxray
from ._image import Image
from ._voxray import (
    Arcball,
    Camera,
    TransferFunction,
    Volume,
    __version__,
    encode_png,
    open,
    option_acts,
    render_options,
    sample,
    sample_preset,
)

__all__ = [
    "Arcball",
    "Camera",
    "Image",
    "Renderer",
    "TransferFunction",
    "Volume",
    "Widget",
    "__version__",
    "encode_png",
    "gallery",
    "open",
    "option_acts",
    "render",
    "render_options",
    "sample",
    "sample_preset",
    "study",
]


def _volume(volume: Any) -> Volume:
    """A Volume from what the functions take: a Volume, a 3-D numpy array, a path."""
    if isinstance(volume, Volume):
        return volume
    if isinstance(volume, (str, os.PathLike)):
        return open(volume)
    if isinstance(volume, np.ndarray):
        return Volume(volume)
    raise TypeError(
        f"expected a voxray.Volume, a 3-D numpy array or a path, got {type(volume).__name__}"
    )


def _given(values: Dict[str, Any], *skip: str) -> Dict[str, Any]:
    return {k: v for k, v in values.items() if v is not None and k not in skip}


_CHANNEL_OPTIONS = ("channels", "labels", "channel_tf", "channel_window", "hide_label", "label_opacity")


def _split_channels(options: Dict[str, Any]) -> Optional[Dict[str, Any]]:
    """The channel options taken out of ``options``, their volumes made Volumes."""
    found = {k: options.pop(k) for k in _CHANNEL_OPTIONS if k in options}
    if not found:
        return None
    if "channels" in found:
        c = found["channels"]
        found["channels"] = [_volume(v) for v in (c if isinstance(c, (list, tuple)) else [c])]
    if "labels" in found:
        found["labels"] = _volume(found["labels"])
    tf = found.get("channel_tf")
    if tf is not None and not isinstance(tf, (list, tuple)):
        found["channel_tf"] = [tf]  # one transfer function, for the one channel
    w = found.get("channel_window")
    if isinstance(w, str) or (isinstance(w, (list, tuple)) and len(w) == 2
                              and all(isinstance(x, (int, float)) for x in w)):
        found["channel_window"] = [w]  # one window
    return found


def render(
    volume: Any,
    mode: Optional[str] = None,
    *,
    tf: Any = None,
    window: Any = None,
    clip_range: Any = None,
    clip_plane: Any = None,
    crop: Any = None,
    step: Optional[float] = None,
    interp: Optional[str] = None,
    interpolation: Optional[str] = None,
    shade: Optional[bool] = None,
    ambient: Optional[float] = None,
    diffuse: Optional[float] = None,
    specular: Optional[float] = None,
    shininess: Optional[float] = None,
    preintegrated: Optional[bool] = None,
    cap: Optional[bool] = None,
    channels: Any = None,
    labels: Any = None,
    channel_tf: Any = None,
    channel_window: Any = None,
    hide_label: Any = None,
    label_opacity: Optional[float] = None,
    iso: Optional[float] = None,
    iso_color: Any = None,
    azimuth: Optional[float] = None,
    elevation: Optional[float] = None,
    zoom: Optional[float] = None,
    fov: Optional[float] = None,
    view: Optional[str] = None,
    size: Any = None,
    projection: Optional[str] = None,
    background: Any = None,
    opacity_correction: Any = None,
    alpha_exponent: Optional[float] = None,
    early_termination: Optional[float] = None,
    jitter: Optional[int] = None,
    backend: Optional[str] = None,
    threads: Optional[int] = None,
    camera: Optional[Camera] = None,
    dtype: Any = None,
) -> Image:
    """Renders ``volume`` (a Volume, a 3-D array indexed (z, y, x), or a path) to an
    (H, W, 4) RGBA array: uint8, or float32 with ``dtype="float32"`` (what
    ``voxray render -o x.npy`` writes, to the bit).

    Every option is ``voxray render``'s under the same name, in either the
    command line's text or Python values; an option left out (None) takes the
    command line's default, and one given where it would do nothing (``iso``
    outside ``mode="iso"``, say) is refused, as the command line refuses it:

    - mode: "xray", "mip", "minip", "composite" (default) or "iso".
    - tf: a preset name (``TransferFunction.presets()``), a ParaView JSON file
      (``"file.json"`` or ``"file.json:Name"``), a matplotlib colormap name, a
      TransferFunction or a ParaView preset dict.
    - window, clip_range: (min, max) or "MIN:MAX", in data units.
    - clip_plane: (nx, ny, nz, d) or "NX,NY,NZ,D", or a list of up to six: the
      half-space n·x < d is kept (world coordinates: voxel (i, j, k) at
      (i·sx, j·sy, k·sz)); crop: ((x0, x1), (y0, y1), (z0, z1)) or
      "X0:X1,Y0:Y1,Z0:Z1" in voxel indices; cap (iso and shaded composite:
      the cut faces lit with their normal, so the cut looks solid).
    - channels: up to three more volumes (Volume, array or path) of the same
      grid, mixed with ``volume`` in one ray (composite, mip, minip), each with
      its own ``channel_tf`` and ``channel_window`` (lists, in order); labels:
      an integer segmentation drawn inside them (composite), with
      ``hide_label`` (a label or a list) and ``label_opacity``. As
      ``voxray render --channel FILE --labels FILE``; ``voxray.render`` only.
    - step (voxels, default 0.5), interp ("linear", "nearest" or "cubic"; interpolation
      is the same), shade (composite), ambient, diffuse, specular, shininess;
      preintegrated (composite: each segment between two samples looked up in
      a pre-integrated table, so thin features show at coarse steps).
    - iso, iso_color ((r, g, b) or "R,G,B" in [0, 1]): mode="iso".
    - azimuth, elevation (degrees), zoom, fov, projection ("perspective" or
      "ortho"), view ("anterior", "posterior", "left", "right", "superior",
      "inferior"), or camera (a voxray.Camera) in place of them all.
    - size: (width, height) or "WxH" (default 512×512); background (r, g, b).
    - opacity_correction (True/False or "on"/"off"), alpha_exponent,
      early_termination (composite); jitter (a seed).
    - backend: "auto" (default: the GPU where there is one), "cpu" or "gpu";
      threads: the CPU's workers.

    The render releases the GIL, and Ctrl-C stops it between tiles
    (KeyboardInterrupt). Bad options raise ValueError or TypeError with the
    command line's message, a missing file FileNotFoundError, a GPU failure
    RuntimeError. The bundled ``sample()`` starts from its gallery preset, as
    ``voxray render --sample`` does.
    """
    options = _given(locals(), "volume")
    extra = _split_channels(options)
    return _voxray.render(_volume(volume), options, extra)


class Renderer:
    """Renderer(volume, backend="auto", threads=None): renders one volume again and again.

    The volume is uploaded to the GPU (or its empty-space blocks built for the
    CPU) once, so each ``render(...)`` costs only the frame. ``render`` takes
    the options of ``voxray.render`` but backend and threads, which are the
    renderer's. A GPU renderer keeps the copy it uploaded: after changing a
    volume's array in place, make a new one.
    """

    def __init__(self, volume: Any, backend: Optional[str] = None, threads: Optional[int] = None):
        self._volume = _volume(volume)
        self._r = _voxray.Renderer(self._volume, backend, threads)

    @property
    def volume(self) -> Volume:
        """The volume it renders."""
        return self._volume

    @property
    def backend(self) -> str:
        """"cpu" or "gpu"."""
        return self._r.backend

    def describe(self) -> str:
        """Which renderer, in words ("CPU, 2 threads", "GPU: llvmpipe (Vulkan)")."""
        return self._r.describe()

    def __repr__(self) -> str:
        return repr(self._r)

    def render(
        self,
        mode: Optional[str] = None,
        *,
        tf: Any = None,
        window: Any = None,
        clip_range: Any = None,
        clip_plane: Any = None,
        crop: Any = None,
        step: Optional[float] = None,
        interp: Optional[str] = None,
        interpolation: Optional[str] = None,
        shade: Optional[bool] = None,
        ambient: Optional[float] = None,
        diffuse: Optional[float] = None,
        specular: Optional[float] = None,
        shininess: Optional[float] = None,
        preintegrated: Optional[bool] = None,
        cap: Optional[bool] = None,
        iso: Optional[float] = None,
        iso_color: Any = None,
        azimuth: Optional[float] = None,
        elevation: Optional[float] = None,
        zoom: Optional[float] = None,
        fov: Optional[float] = None,
        view: Optional[str] = None,
        size: Any = None,
        projection: Optional[str] = None,
        background: Any = None,
        opacity_correction: Any = None,
        alpha_exponent: Optional[float] = None,
        early_termination: Optional[float] = None,
        jitter: Optional[int] = None,
        camera: Optional[Camera] = None,
        dtype: Any = None,
    ) -> Image:
        """One frame, with the options of ``voxray.render`` (but backend and threads)."""
        return self._r._render(_given(locals(), "self"))


def __getattr__(name: str) -> Any:
    # The widget needs anywidget; import it only when asked for.
    if name == "Widget":
        from .widget import Widget

        return Widget
    raise AttributeError(f"module 'voxray' has no attribute '{name}'")


def study(volume: Any, out: str | os.PathLike, **options: Any) -> Dict[str, Any]:
    """Speed against quality (``voxray study``): renders ``volume`` over a grid of
    settings into an HTML report in ``out``; returns the results (as
    ``results.json`` holds them) with the report's path under "report" and
    the narrative under "narrative". Options: mode, quick, steps, native,
    frames, gpu, detail, preset, and the render options."""
    return _voxray.study(_volume(volume), os.fspath(out), options)


def gallery(volumes: Any = (), out: str | os.PathLike = "gallery", **options: Any) -> Dict[str, Any]:
    """The gallery (``voxray gallery``): each volume with its stored presets, into
    an HTML contact sheet in ``out``; returns {"index": path, "shots": [...]}.
    ``volumes`` are paths or Volumes; options: sample, presets, presets_only, size."""
    if isinstance(volumes, (str, os.PathLike, Volume)):
        volumes = [volumes]
    return _voxray.gallery(list(volumes), os.fspath(out), options)
