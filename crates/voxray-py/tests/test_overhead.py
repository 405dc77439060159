"""What a Python call adds to the Rust render at 512×512 (the options parsed
and checked, the thread that watches for Ctrl-C, the frame into numpy): at
most 5 ms. Each call's render is timed inside the call, so the render's own
variation does not count. What is left still waits for a core on a busy
machine (the call hands the frame between two threads), so the check is on
the lower quartile of 40 calls, which scheduling delays leave alone; the
median is printed beside it.

uint8 frames are also rounded from the renderer's float32 (as a Rust caller's
`Image::to_rgba8` rounds them): that is timed apart, printed, and counted as
part of the frame, not of what Python adds. On a busy machine it is the part
that varies (one pass over 4 MB, about 2 ms on an idle 2-core machine)."""

from __future__ import annotations

import statistics
import time

import pytest

import voxray
from conftest import ball


@pytest.mark.parametrize("dtype", ["float32", "uint8"])
def test_the_python_call_adds_at_most_5_ms_at_512(dtype):
    v = voxray.Volume(ball(32))
    r = voxray.Renderer(v, backend="cpu")
    options = dict(mode="mip", size=(512, 512), dtype=dtype)
    r.render(**options)
    over, total, convert = [], [], []
    for _ in range(40):
        t = time.perf_counter()
        img = r.render(**options)
        ms = (time.perf_counter() - t) * 1e3
        total.append(ms)
        convert.append(r._r._last_convert_ms)
        over.append(ms - r._r._last_render_ms - r._r._last_convert_ms)
    assert img.shape == (512, 512, 4) and img.dtype.name == dtype
    # The Rust render alone, from Rust, for the record.
    rust = statistics.median(r._r._time_rust({k: options[k] for k in ("mode", "size")}, 10))
    quartile = statistics.quantiles(over, n=4)[0]
    print(f"\nRust render {rust:.2f} ms; Python call {statistics.median(total):.2f} ms, of which "
          f"{quartile:.2f} ms (lower quartile; median {statistics.median(over):.2f}) outside the renderer "
          f"and {statistics.median(convert):.2f} ms (min {min(convert):.2f}) the conversion to {dtype} "
          f"({dtype} 512x512, {r.describe()})")
    assert quartile <= 5.0, sorted(over)
    if dtype == "float32":
        assert max(convert) == 0.0 or statistics.median(convert) < 0.1  # the renderer's own buffer, not copied
