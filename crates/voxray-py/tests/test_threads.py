"""Renders release the GIL, and Ctrl-C stops one between tiles."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np

import voxray

LONG = dict(mode="composite", shade=True, step=0.05, size=(1024, 1024), backend="cpu")


def test_another_thread_runs_while_a_render_does():
    v = voxray.sample()
    count = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        time.sleep(0.05)
        before = count[0]
        t0 = time.perf_counter()
        img = voxray.render(v, **{**LONG, "size": (512, 512), "step": 0.2})
        seconds = time.perf_counter() - t0
        during = count[0] - before
    finally:
        stop.set()
        t.join()
    assert img.shape == (512, 512, 4)
    print(f"counter thread: {during} steps during a {seconds:.2f} s render")
    # Holding the GIL, the render would let the thread take almost none.
    assert during > 10_000 * seconds, (during, seconds)


CHILD = r"""
import os, signal, sys, threading, time
import voxray
v = voxray.sample()
# 2048² (about 2 s here): the interrupt must come before the frame is done.
opts = dict(mode="composite", shade=True, step=0.05, size=(2048, 2048), backend="cpu")
threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
t0 = time.perf_counter()
try:
    voxray.render(v, **opts)
    print("finished", time.perf_counter() - t0)
except KeyboardInterrupt:
    print("interrupted", time.perf_counter() - t0)
    small = voxray.render(v, size=(16, 16), backend="cpu")   # and renders again after
    print("again", small.shape)
"""


def test_ctrl_c_stops_a_render_between_tiles():
    # How long the child's whole frame takes here (a sixteenth of it, times sixteen).
    t0 = time.perf_counter()
    voxray.render(voxray.sample(), **{**LONG, "size": (512, 512)})
    full = 16 * (time.perf_counter() - t0)
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    assert lines[0].startswith("interrupted"), out.stdout
    took = float(lines[0].split()[1])
    print(f"Ctrl-C after 0.5 s: stopped at {took:.2f} s of a {full:.1f} s frame")
    assert took < 0.5 + min(2.0, full / 2), (took, full)
    assert "again (16, 16, 4)" in out.stdout


def test_renders_from_threads_at_once():
    v = voxray.Volume(np.random.default_rng(1).random((20, 20, 20), dtype=np.float32))
    r = voxray.Renderer(v, backend="cpu")
    want = r.render("mip", size=(32, 32))
    results = []

    def go():
        results.append(r.render("mip", size=(32, 32)))

    threads = [threading.Thread(target=go) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 4 and all(np.array_equal(x, want) for x in results)
