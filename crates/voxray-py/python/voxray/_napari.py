"""The napari reader (npe2): napari opens every format voxray reads, with the
spacing as the layer's scale (napari's axes are (z, y, x), as ``Volume.data``'s)."""


from __future__ import annotations

import os
from typing import Any, Callable, List, Optional, Sequence, Tuple, Union

PathOrPaths = Union[str, Sequence[str]]
LayerData = Tuple[Any, dict, str]


def get_reader(path: PathOrPaths) -> Optional[Callable[[PathOrPaths], List[LayerData]]]:
    """napari's reader hook: a reader for one path voxray can open, else None."""
    if not isinstance(path, (str, os.PathLike)):
        paths = list(path)
        if len(paths) != 1:
            return None
        path = paths[0]
    p = os.fspath(path)
    if not (os.path.isfile(p) or os.path.isdir(p)):
        return None
    if os.path.isdir(p):
        # A folder voxray reads: DICOM, a TIFF series, OME-Zarr.
        return read
    from ._voxray import _can_read

    return read if _can_read(p) else None


def read(path: PathOrPaths) -> List[LayerData]:
    """The volume at ``path`` as one image layer: the voxels (z, y, x), not
    copied, with the spacing as the scale and the origin as the translation."""
    from . import open as voxray_open

    if not isinstance(path, (str, os.PathLike)):
        path = list(path)[0]
    v = voxray_open(path)
    meta = {
        "name": v.name,
        "scale": tuple(reversed(v.spacing)),
        "metadata": {
            "voxray": {
                "dims": v.dims,
                "spacing": v.spacing,
                "value_range": v.value_range,
                "origin": v.origin,
                "directions": v.directions,
                "notes": v.notes,
            }
        },
    }
    d = v.directions
    if v.origin is not None and d is not None and all(
        abs(d[i][j] - (1.0 if i == j else 0.0)) < 1e-6 for i in range(3) for j in range(3)
    ):
        # Axes along LPS: the origin places the layer (napari has no rotation here).
        meta["translate"] = tuple(reversed(v.origin))
    lo, hi = v.value_range
    if hi > lo:
        meta["contrast_limits"] = (lo, hi)
    return [(v.data, meta, "image")]
