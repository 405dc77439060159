"""voxray.Image: a rendered frame, an (H, W, 4) numpy array that shows itself in notebooks."""

from __future__ import annotations

import os

import numpy as np


class Image(np.ndarray):
    """A rendered frame: an (H, W, 4) numpy array, RGBA, row 0 at the top.

    uint8 holds what the command line's PNG holds (colour and opacity rounded
    to 8 bits); float32 what its ``.npy`` holds (colour composited over the
    background, alpha the accumulated opacity). Everything numpy does works on
    it; in a notebook it displays as a picture (``_repr_png_``).
    """

    def _repr_png_(self):
        if self.ndim == 3 and self.shape[2] in (3, 4) and self.size:
            from ._voxray import encode_png

            return encode_png(np.asarray(self))
        return None

    def save(self, path: str | os.PathLike) -> None:
        """Writes the frame as the command line would: ``.png`` (RGB, 8 bits) or ``.npy``."""
        p = os.fspath(path)
        ext = os.path.splitext(p)[1].lower()
        a = np.asarray(self)
        if ext == ".png":
            from ._voxray import encode_png

            with open(p, "wb") as f:
                f.write(encode_png(np.ascontiguousarray(a[..., :3])))
        elif ext == ".npy":
            np.save(p, a)
        else:
            raise ValueError(f"{p}: output must end in .png or .npy")
