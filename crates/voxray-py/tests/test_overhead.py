"""What a Python call adds to the Rust render at 512×512 (the options parsed
and checked, the thread that watches for Ctrl-C, the frame into numpy): at
most 5 ms. Each call's render is timed inside the call, so the render's own
variation (a shared machine) does not count."""

from __future__ import annotations

import statistics
import time

import voxray
from conftest import ball


def test_the_python_call_adds_at_most_5_ms_at_512():
    v = voxray.Volume(ball(32))
    r = voxray.Renderer(v, backend="cpu")
    options = dict(mode="mip", size=(512, 512))
    r.render(**options)
    over, total = [], []
    for _ in range(40):
        t = time.perf_counter()
        r.render(**options)
        ms = (time.perf_counter() - t) * 1e3
        total.append(ms)
        over.append(ms - r._r._last_render_ms)
    # The Rust render alone, from Rust, for the record.
    rust = statistics.median(r._r._time_rust(options, 10))
    o = statistics.median(over)
    print(f"\nRust render {rust:.2f} ms; Python call {statistics.median(total):.2f} ms, of which "
          f"{o:.2f} ms outside the renderer (uint8 512x512, {r.describe()})")
    assert o <= 5.0, over
