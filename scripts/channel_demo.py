#!/usr/bin/env python3
"""The inputs of README's channel and label pictures, from the shared data's engine CT:

    scripts/channel_demo.py ../shared/data/volumes/engine.nrrd OUT_DIR

writes OUT_DIR/engine-edges.nrrd (its gradient magnitude, a feature channel on the same grid) and
OUT_DIR/engine-parts.nrrd (a label volume: the metal, value 120 and up, cut into three parts along x,
labels 1, 2 and 3). Needs numpy only (the NRRD is read and written here: gzip, one file)."""
import gzip
import pathlib
import sys

import numpy as np


def read(path):
    raw = pathlib.Path(path).read_bytes()
    end = raw.index(b"\n\n")
    fields = {}
    for line in raw[:end].decode().splitlines()[1:]:
        if ":" in line and not line.startswith("#"):
            k, v = line.split(":", 1)
            fields[k.strip()] = v.strip()
    assert fields.get("encoding") == "gzip" and fields.get("type") in ("uint8", "unsigned char"), fields
    sizes = [int(s) for s in fields["sizes"].split()]
    data = np.frombuffer(gzip.decompress(raw[end + 2:]), dtype=np.uint8).reshape(sizes[::-1])
    return data, fields["spacings"]


def write(path, a, spacings):
    z, y, x = a.shape
    head = (f"NRRD0004\ntype: uint8\ndimension: 3\nsizes: {x} {y} {z}\nspacings: {spacings}\n"
            "kinds: domain domain domain\nendian: little\nencoding: gzip\n\n")
    pathlib.Path(path).write_bytes(head.encode() + gzip.compress(np.ascontiguousarray(a).tobytes(), 6))


def main():
    src, out = sys.argv[1], pathlib.Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    a, spacings = read(src)
    gz, gy, gx = np.gradient(a.astype(np.float32))
    write(out / "engine-edges.nrrd", np.clip(np.sqrt(gx * gx + gy * gy + gz * gz), 0, 255).astype(np.uint8), spacings)
    x = np.arange(a.shape[2])[None, None, :]
    metal = a >= 120
    parts = np.zeros(a.shape, np.uint8)
    parts[metal & (x < 110)] = 1
    parts[metal & (x >= 110) & (x < 150)] = 2
    parts[metal & (x >= 150)] = 3
    write(out / "engine-parts.nrrd", parts, spacings)


if __name__ == "__main__":
    main()
