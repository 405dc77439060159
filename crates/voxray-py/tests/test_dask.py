"""voxray.dask: sort-last frames on a distributed.LocalCluster of worker
processes, against the single-machine render of the same volume: within one
8-bit level per channel in every mode with early termination off (the float
frames differ by ~1e-6), within three with it on; views from several sides
so the visibility order runs both ways along each axis; a worker killed in
the middle of a frame; a volume larger than one worker's memory budget."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

import voxray

da = pytest.importorskip("dask.array")
distributed = pytest.importorskip("distributed")
import voxray.dask as vdask  # noqa: E402

VIEWS = [dict(azimuth=0, elevation=0), dict(azimuth=180, elevation=10), dict(azimuth=90, elevation=35),
         dict(azimuth=-90, elevation=-30), dict(azimuth=30, elevation=20, projection="orthographic")]


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def lobster():
    v = voxray.sample()
    return np.asarray(v.data), v.spacing


def _diff(a, b):
    return int(np.abs(a.astype(np.int16) - b.astype(np.int16)).max())


CASES = [
    dict(mode="xray"), dict(mode="mip"), dict(mode="minip"),
    dict(mode="composite", tf="viridis"), dict(mode="composite", tf="viridis", shade=True),
    dict(mode="iso", iso=60), dict(mode="composite", tf="viridis", preintegrated=True),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(str(v) for v in c.values()))
def test_every_mode_matches_the_single_render(client, lobster, case):
    data, spacing = lobster
    arr = da.from_array(data, chunks=(24, 96, 80))  # uneven, not multiples of 8 everywhere
    vol = vdask.DaskVolume(arr, client, spacing=spacing, persist=True)
    single_volume = voxray.Volume(data, spacing=spacing)
    for view in VIEWS:
        opts = dict(case, size=(88, 64), step=0.7, **view)
        if case["mode"] == "composite":
            opts["early_termination"] = 1.0
        got = vol.render(**opts)
        want = voxray.render(single_volume, backend="cpu", **opts)
        assert got.shape == want.shape
        assert (want[..., 3] > 0).sum() > 200, f"{case} {view}: the frame shows too little"
        assert _diff(got, want) <= 1, f"{case} {view}: differs by {_diff(got, want)}"
    # dtype="float32" gives the float image, as voxray.render does.
    f = vol.render(dtype="float32", **opts)
    assert f.dtype == np.float32
    assert np.abs(f - voxray.render(single_volume, backend="cpu", dtype="float32", **opts)).max() < 1e-4


def test_early_termination_stays_within_three_levels(client, lobster):
    data, spacing = lobster
    vol = vdask.DaskVolume(da.from_array(data, chunks=(32, 128, 96)), client, spacing=spacing, persist=True)
    single_volume = voxray.Volume(data, spacing=spacing)
    for view in VIEWS[:3]:
        opts = dict(mode="composite", tf="viridis", size=(88, 64), step=0.7, **view)
        d = _diff(vol.render(**opts), voxray.render(single_volume, backend="cpu", **opts))
        assert d <= 3, f"{view}: {d}"


def test_defaults_come_from_the_whole_volume(client, lobster):
    data, spacing = lobster
    vol = vdask.DaskVolume(da.from_array(data, chunks=(32, 128, 128)), client, spacing=spacing)
    facts = vol.facts()
    v = voxray.Volume(data, spacing=spacing)
    assert facts["value_range"] == v.value_range
    assert facts["threshold"] == v.threshold


def test_bad_options_are_refused_on_the_client(client, lobster):
    data, spacing = lobster
    vol = vdask.DaskVolume(da.from_array(data, chunks=(32, 128, 128)), client, spacing=spacing)
    with pytest.raises(ValueError, match="step"):
        vol.render(step=-1)
    with pytest.raises(TypeError):
        vol.render(bogus=3)
    with pytest.raises(TypeError, match="dask array"):
        vdask.DaskVolume(data, client)


def test_an_ome_zarr_path_is_read_by_the_tasks(client, tmp_path, voxray_bin):
    import subprocess
    out = tmp_path / "lobster.ome.zarr"
    subprocess.run([str(voxray_bin), "convert", "--sample", str(out)], check=True, capture_output=True)
    v = voxray.open(out)
    opts = dict(mode="mip", size=(64, 48), azimuth=40, elevation=20)
    got = vdask.render(out, client, **opts)
    want = voxray.render(v, backend="cpu", **opts)
    assert _diff(got, want) <= 1
    # The command line's form: python -m voxray.dask INPUT SCHEDULER -o OUT --OPTION VALUE.
    import sys
    from PIL import Image as PILImage
    png = tmp_path / "mip.png"
    r = subprocess.run([sys.executable, "-m", "voxray.dask", str(out), client.scheduler.address, "-o", str(png),
                        "--mode", "mip", "--size", "64x48", "--azimuth", "40", "--elevation", "20"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert _diff(np.asarray(PILImage.open(png).convert("RGB")), want[..., :3]) <= 1
    r = subprocess.run([sys.executable, "-m", "voxray.dask", str(out), client.scheduler.address, "-o", str(png),
                        "--step", "-2"], capture_output=True, text=True)
    assert r.returncode == 2 and "step" in r.stderr, r.stderr
    # And the binary's: voxray render INPUT --dask SCHEDULER -o OUT.png (through this interpreter).
    png2 = tmp_path / "mip2.png"
    r = subprocess.run([str(voxray_bin), "render", str(out), "--dask", client.scheduler.address, "-o", str(png2),
                        "--mode", "mip", "--size", "64x48", "--azimuth", "40", "--elevation", "20"],
                       capture_output=True, text=True, env={**os.environ, "VOXRAY_PYTHON": sys.executable})
    assert r.returncode == 0, r.stderr
    assert png2.read_bytes() == png.read_bytes()


def test_a_worker_killed_mid_frame_is_recovered(lobster):
    data, spacing = lobster
    with distributed.LocalCluster(n_workers=3, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=50) as cluster, \
            distributed.Client(cluster) as c:
        vol = vdask.DaskVolume(da.from_array(data, chunks=(16, 48, 48)), c, spacing=spacing)
        opts = dict(mode="composite", tf="viridis", shade=True, size=(200, 160), step=0.3,
                    early_termination=1.0, azimuth=25, elevation=30)
        frame = vol.frame(**opts)
        future = c.compute(vol.graph(frame))
        # Once parts have finished (and so are held by workers), kill one
        # that holds some: the scheduler reruns what was lost.
        deadline = time.time() + 60
        victim = None
        while time.time() < deadline and victim is None:
            for key, holders in c.who_has().items():
                if "voxray-part" in str(key) and holders:
                    victim = holders[0]
                    break
            time.sleep(0.05)
        assert victim is not None, "no part finished within a minute"
        assert not future.done(), "the frame finished before a worker could be killed"
        nanny = next(n for n in cluster.workers.values() if n.worker_address == victim)
        os.kill(nanny.process.process.pid, signal.SIGKILL)
        merged = future.result(timeout=300)
        got = vol.finish(merged, frame)
        want = voxray.render(voxray.Volume(data, spacing=spacing), backend="cpu", **opts)
        assert _diff(got, want) <= 1


def _ball(loc, n):
    """A box of a ball's density field in an n³ grid (uint8): `loc` the
    (start, stop) rows along z, y, x."""
    (z0, z1), (y0, y1), (x0, x1) = loc
    z, y, x = np.ogrid[z0:z1, y0:y1, x0:x1]
    c = np.float32((n - 1) / 2)
    r = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2, dtype=np.float32)
    return np.clip(255 - 2 * r, 0, 255).astype(np.uint8)


def test_a_volume_larger_than_a_workers_budget(tmp_path):
    n = 704  # 349 MB of uint8, each worker allowed 300 MiB
    budget = 300 * 2**20
    assert n**3 > budget
    with distributed.LocalCluster(n_workers=3, threads_per_worker=1, processes=True, memory_limit=budget,
                                  dashboard_address=None, silence_logs=50,
                                  local_directory=str(tmp_path)) as cluster, distributed.Client(cluster) as c:
        # Made on the workers, chunk by chunk: the client never holds it.
        arr = da.map_blocks(lambda block_info=None: _ball(block_info[None]["array-location"], n),
                            chunks=((64,) * 11, (176,) * 4, (176,) * 4), dtype=np.uint8,
                            meta=np.zeros((0, 0, 0), np.uint8))
        vol = vdask.DaskVolume(arr, c, persist=True)
        opts = dict(mode="mip", size=(64, 64), step=1.5, azimuth=30, elevation=25)
        got = vol.render(**opts)
        held = c.run(lambda dask_worker: dask_worker.data.fast.total_weight if hasattr(dask_worker.data, "fast") else 0)
    whole = _ball(((0, n), (0, n), (0, n)), n)
    want = voxray.render(voxray.Volume(whole), backend="cpu", **opts)
    assert _diff(got, want) <= 1
    assert max(held.values()) < budget, held
