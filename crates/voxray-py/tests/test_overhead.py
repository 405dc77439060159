"""What a Python call adds to the Rust render: at most 5 ms at 512×512
(parsing the options, the checks, the thread that watches for Ctrl-C, the
frame into numpy)."""

from __future__ import annotations

import statistics

import voxray


def test_the_python_call_adds_at_most_5_ms_at_512():
    v = voxray.sample()
    r = voxray.Renderer(v, backend="cpu")
    options = dict(mode="mip", size=(512, 512), step=2.0)
    r.render(**options)
    py, rust = [], []
    import time

    for _ in range(5):
        rust += r._r._time_rust(options, 4)
        for _ in range(4):
            t = time.perf_counter()
            r.render(**options)
            py.append((time.perf_counter() - t) * 1e3)
    over = statistics.median(py) - statistics.median(rust)
    print(f"Rust render {statistics.median(rust):.2f} ms, Python call {statistics.median(py):.2f} ms: "
          f"overhead {over:.2f} ms at 512x512 ({r.describe()})")
    assert over <= 5.0, (over, py, rust)
