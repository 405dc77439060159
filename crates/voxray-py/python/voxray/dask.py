"""Sort-last rendering on Dask: a volume too large for one machine rendered
by the workers that hold its chunks, the partial images composited in
visibility order by a tree of Dask tasks (``voxray_cpu::part`` does the
work; ARCHITECTURE.md says why the image is the single render's)::

    from dask.distributed import Client
    import voxray.dask
    client = Client("tcp://scheduler:8786")
    image = voxray.dask.render("scan.ome.zarr", client, mode="composite", shade=True)
    image.save("scan.png")

``source`` is an OME-Zarr path (each task reads its own part from the
store) or a dask array indexed (z, y, x) with ``spacing=(sx, sy, sz)``.
The render options are ``voxray.render``'s. ``DaskVolume`` keeps a volume
(and its statistics) for many frames; ``persist=True`` keeps the chunks in
the workers' memory between frames. Parts are the chunks (borders moved down
to multiples of 8 voxels), or unions of them at least ``part_edge`` voxels a
side (an OME-Zarr's default: 256): each part costs a partial image.
"""

from __future__ import annotations

import math
import os
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import _voxray
from ._image import Image

__all__ = ["DaskVolume", "render"]

BLOCK = 8  # the skipping blocks' edge: parts' borders are multiples of it


class _ZarrBoxes:
    """An OME-Zarr image's level 0 as an array dask slices: each slice is read
    by the task that needs it, on its worker (only the path travels)."""

    def __init__(self, path: str):
        self.path = os.fspath(path)
        info = _voxray.zarr_info(self.path)
        x, y, z = info["dims"]
        self.shape = (z, y, x)
        self.dtype = np.dtype(info["dtype"])
        self.ndim = 3
        self.info = info

    def __getitem__(self, key):
        box = []
        for k, n in zip(key, self.shape):
            start, stop, _ = k.indices(n)
            box.append((start, max(stop - start, 0)))
        (z0, nz), (y0, ny), (x0, nx) = box
        if nz == 0 or ny == 0 or nx == 0:
            return np.zeros((nz, ny, nx), self.dtype)
        return _voxray.zarr_read(self.path, (x0, y0, z0), (nx, ny, nz))


def _borders(chunks: Sequence[int], n: int, edge: int = 1) -> List[int]:
    """Part borders along an axis: the chunk borders, each moved down to a
    multiple of BLOCK (parts are whole skipping blocks), skipping those that
    would leave a part shorter than `edge` voxels (parts of several chunks)."""
    out, at = [0], 0
    for c in chunks:
        at += c
        b = n if at >= n else (at // BLOCK) * BLOCK
        if b > out[-1] and (b - out[-1] >= edge or b == n):
            out.append(b)
    if out[-1] != n:
        out.append(n)
    return out


def _part_range(block: np.ndarray) -> Optional[Tuple[float, float]]:
    return _voxray.dask_range(_voxray.Volume(block))


def _part_histogram(block: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return np.asarray(_voxray.dask_histogram(_voxray.Volume(block), lo, hi), dtype=np.int64)


def _read_part(path: str, origin, size):
    """A part's voxels and apron, read from the store by the task (on its worker)."""
    return _voxray.zarr_read(path, tuple(origin), tuple(size))


def _gather_part(block):
    """A part's voxels and apron from the dask array's chunks (one array)."""
    return np.ascontiguousarray(block)


def _render_part(block, origin, cells, whole, frame):
    part = _voxray.Volume(block, spacing=whole["spacing"])
    return _voxray.dask_render_part(part, origin, cells, whole, frame)


def _merge(front, back):
    return _voxray.dask_merge(front, back)


class DaskVolume:
    """A volume held in chunks by Dask: an OME-Zarr path, or a dask array
    indexed (z, y, x) with its ``spacing`` (sx, sy, sz). Its value range and
    Otsu threshold (the defaults of window and isovalue, as ``voxray.render``
    finds them) are computed on the workers once, or read from the store."""

    def __init__(self, source: Any, client: Any = None, *, spacing: Any = None,
                 name: Optional[str] = None, persist: bool = False, part_edge: Optional[int] = None):
        import dask.array as da

        self.client = client
        stats = None
        self.path = None
        if isinstance(source, (str, os.PathLike)):
            self.path = os.fspath(source)
            boxes = _ZarrBoxes(source)
            cz, cy, cx = boxes.info["chunks"][2], boxes.info["chunks"][1], boxes.info["chunks"][0]
            # Read a few of the file's chunks at a time.
            grow = [max(1, math.ceil(64 / c)) for c in (cz, cy, cx)]
            arr = da.from_array(boxes, chunks=(cz * grow[0], cy * grow[1], cx * grow[2]),
                                asarray=False, fancy=False, lock=False)
            # Each part costs a whole partial image, so a file's parts are
            # its chunks put together to at least 256 voxels a side.
            part_edge = 256 if part_edge is None else part_edge
            spacing = spacing if spacing is not None else boxes.info["spacing"]
            name = name or boxes.info["name"]
            stats = boxes.info["statistics"]
        else:
            arr = source
            if not hasattr(arr, "chunks") or getattr(arr, "ndim", 0) != 3:
                raise TypeError("voxray.dask takes an OME-Zarr path or a 3-D dask array indexed (z, y, x)")
        self.array = arr
        self.spacing = tuple(float(s) for s in (spacing if spacing is not None else (1.0, 1.0, 1.0)))
        z, y, x = arr.shape
        self.dims = (int(x), int(y), int(z))
        self.name = name or "dask array"
        # Part borders per axis x, y, z.
        self.borders = [_borders(arr.chunks[2 - a], self.dims[a], part_edge or 1) for a in range(3)]
        self._stats = stats
        # Each part's voxels with an apron for steps up to 4 (`part::apron`):
        # one task's value each, kept on its worker with persist=True, so that
        # a frame moves partial images only, never voxels.
        self.apron = 4 + 4
        self._blocks = self._part_blocks(self.apron)
        if persist and client is not None:
            keys = list(self._blocks)
            self._blocks = dict(zip(keys, client.persist([self._blocks[k] for k in keys])))

    def _cells(self, i: int, j: int, k: int):
        b = self.borders
        return [(b[0][i], b[0][i + 1]), (b[1][j], b[1][j + 1]), (b[2][k], b[2][k + 1])]

    def _box(self, cells, apron: int):
        lo = [max(c[0] - apron, 0) for c in cells]
        hi = [min(c[1] + 1 + apron, n) for c, n in zip(cells, self.dims)]
        return lo, hi

    def _part_blocks(self, apron: int) -> Dict[Tuple[int, int, int], Any]:
        """Each part's voxels and `apron`, as a dask Delayed per part."""
        import dask

        out = {}
        for i in range(len(self.borders[0]) - 1):
            for j in range(len(self.borders[1]) - 1):
                for k in range(len(self.borders[2]) - 1):
                    lo, hi = self._box(self._cells(i, j, k), apron)
                    key = f"voxray-voxels-{dask.base.tokenize(self.path or self.array.name, lo, hi)}"
                    if self.path is not None:
                        size = [h - l for l, h in zip(lo, hi)]
                        out[i, j, k] = dask.delayed(_read_part, pure=True)(self.path, lo, size, dask_key_name=key)
                    else:
                        block = self.array[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]]
                        out[i, j, k] = dask.delayed(_gather_part, pure=True)(block, dask_key_name=key)
        return out

    # -- statistics -------------------------------------------------------------------
    def _compute(self, tasks):
        import dask

        if self.client is not None:
            return self.client.compute(tasks, sync=True)
        return dask.compute(*tasks)

    def facts(self) -> Dict[str, Any]:
        """The whole volume as the frame needs it: dims, spacing, value range, threshold."""
        if self._stats is None:
            import dask

            blocks = self.array.to_delayed().ravel()
            ranges = [r for r in self._compute([dask.delayed(_part_range)(b) for b in blocks]) if r]
            if ranges:
                lo, hi = min(r[0] for r in ranges), max(r[1] for r in ranges)
                hists = self._compute([dask.delayed(_part_histogram)(b, lo, hi) for b in blocks])
                counts = np.sum(hists, axis=0)
                self._stats = ((lo, hi), _voxray.dask_otsu([int(c) for c in counts], lo, hi))
            else:
                self._stats = ((0.0, 0.0), 0.0)
        (lo, hi), threshold = self._stats
        return {"name": self.name, "dims": list(self.dims), "spacing": list(self.spacing),
                "value_range": (float(lo), float(hi)), "threshold": float(threshold)}

    # -- frames -----------------------------------------------------------------------
    def frame(self, **options: Any) -> str:
        """The frame ``render(**options)`` draws, as JSON (checked here, on the client)."""
        return _voxray.dask_frame(self.facts(), options)

    def graph(self, frame: str):
        """The frame's task graph: a dask Delayed whose value is the merged partial."""
        import dask

        whole = self.facts()
        apron = _voxray.dask_apron(frame)
        b = self.borders
        # A frame whose step needs more apron than the parts hold reads its own.
        blocks = self._blocks if apron <= self.apron else self._part_blocks(apron)
        held = self.apron if apron <= self.apron else apron

        def leaf(i, j, k):
            cells = self._cells(i, j, k)
            lo, _ = self._box(cells, held)
            return dask.delayed(_render_part, pure=True)(
                blocks[i, j, k], tuple(lo), tuple(cells), whole, frame,
                dask_key_name=f"voxray-part-{dask.base.tokenize(frame, self.name, i, j, k, held)}")

        def tree(r):
            a = max(range(3), key=lambda ax: len(r[ax]))
            if len(r[a]) == 1:
                return leaf(r[0][0], r[1][0], r[2][0])
            mid = len(r[a]) // 2
            lo, hi = list(r), list(r)
            lo[a], hi[a] = r[a][:mid], r[a][mid:]
            front, back = tree(lo), tree(hi)
            if not _voxray.dask_low_side_first(frame, self.spacing, a, b[a][r[a][mid]]):
                front, back = back, front
            return dask.delayed(_merge, pure=True)(front, back)

        return tree([list(range(len(b[a]) - 1)) for a in range(3)])

    def render(self, **options: Any) -> Image:
        """The frame of ``voxray.render(volume, **options)``, rendered in parts
        on the workers; the options are checked on the client first
        (``dtype="float32"`` as there: the float image)."""
        frame = self.frame(**options)
        (merged,) = self._compute([self.graph(frame)])
        return self.finish(merged, frame, options.get("dtype"))

    def finish(self, merged, frame: str, dtype: Any = None) -> Image:
        """The image from the merged partial (on the client: it is one frame)."""
        pixels = _voxray.dask_finish(merged, self.facts(), frame)
        if dtype is not None and np.dtype(dtype) == np.float32:
            return pixels.view(Image)
        # Rounded as the command line's PNG rounds (`image::to_u8`: half up, in f32).
        y = np.clip(pixels, np.float32(0), np.float32(1)) * np.float32(255)
        i = y.astype(np.int32)
        return (i + ((y - i.astype(np.float32)) >= np.float32(0.5))).astype(np.uint8).view(Image)


def render(source: Any, client: Any = None, *, spacing: Any = None, **options: Any) -> Image:
    """Renders ``source`` (an OME-Zarr path or a dask array indexed (z, y, x))
    on Dask: ``client`` (a ``distributed.Client``; None: the default scheduler),
    the options of ``voxray.render``. See the module's docs."""
    return DaskVolume(source, client, spacing=spacing).render(**options)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m voxray.dask INPUT SCHEDULER -o OUT.png [--OPTION VALUE ...]``:
    ``voxray render``'s options (``--mode mip``, ``--azimuth 30``, ``--shade``),
    passed to ``render`` as the command line's text; INPUT an OME-Zarr path,
    SCHEDULER a Dask scheduler's address."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m voxray.dask", description=main.__doc__)
    ap.add_argument("input")
    ap.add_argument("scheduler")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--frame-json", help="the frame as `voxray render --dask` describes it (settings, view, size)")
    args, rest = ap.parse_known_args(argv)
    if args.frame_json and rest:
        ap.error("--frame-json holds every option; give no others")
    options: Dict[str, Any] = {}
    i = 0
    while i < len(rest):
        key = rest[i]
        if not key.startswith("--"):
            ap.error(f"expected an option, got {key!r}")
        name = key[2:].replace("-", "_")
        if i + 1 < len(rest) and not rest[i + 1].startswith("--"):
            options[name] = rest[i + 1]
            i += 2
        else:
            options[name] = True
            i += 1
    from distributed import Client

    try:
        with Client(args.scheduler) as client:
            if args.frame_json:
                vol = DaskVolume(args.input, client)
                frame = _voxray.dask_frame_of_view(vol.facts(), args.frame_json)
                (merged,) = vol._compute([vol.graph(frame)])
                image = vol.finish(merged, frame)
            else:
                image = render(args.input, client, **options)
    except (ValueError, TypeError, OSError) as e:
        print(f"voxray.dask: {e}", file=sys.stderr)
        return 2
    image.save(args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
