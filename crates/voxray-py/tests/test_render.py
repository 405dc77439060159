"""voxray.render and voxray.Renderer: every option of `voxray render`, under
its name, and the same bytes as the command line for every mode."""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest

import voxray
from conftest import run_cli, write_nrrd

# One setting per mode, options the mode acts on included.
MODE_CASES = {
    "xray": ["--mode", "xray", "--window", "0:3000"],
    "mip": ["--mode", "mip", "--clip-range", "5:90", "--tf", "hot-metal", "--azimuth", "30"],
    "minip": ["--mode", "minip", "--elevation", "20", "--projection", "ortho"],
    "composite": ["--mode", "composite", "--tf", "viridis", "--shade", "--specular", "0.6",
                  "--step", "0.7", "--background", "0.1,0.2,0.3", "--jitter", "7",
                  "--clip-plane", "1,0,0.5,20", "--crop", "2:25,0:25,1:18", "--cap"],
    "iso": ["--mode", "iso", "--iso", "40", "--iso-color", "0.9,0.6,0.3", "--zoom", "1.3",
            "--fov", "40", "--interp", "nearest"],
    "cubic": ["--mode", "composite", "--tf", "viridis", "--shade", "--interp", "cubic", "--step", "0.8",
              "--preintegrated"],
}


def cli_to_kwargs(args: list[str]) -> dict:
    """The command line's flags as render()'s keyword arguments, values as text."""
    kw, i = {}, 0
    while i < len(args):
        name = args[i][2:].replace("-", "_")
        if i + 1 < len(args) and not args[i + 1].startswith("--"):
            kw[name] = args[i + 1]
            i += 2
        else:
            kw[name] = True
            i += 1
    return kw


@pytest.mark.parametrize("mode", list(MODE_CASES))
def test_the_same_bytes_as_the_command_line(mode, tmp_path, voxray_bin, ball_array):
    nrrd = write_nrrd(tmp_path / "ball.nrrd", ball_array, (1.0, 1.0, 1.5))
    args = MODE_CASES[mode] + ["--size", "48x40", "--backend", "cpu"]
    run_cli(voxray_bin, "render", str(nrrd), "-o", str(tmp_path / "x.npy"), "--quiet", *args)
    run_cli(voxray_bin, "render", str(nrrd), "-o", str(tmp_path / "x.png"), "--quiet", *args)
    cli = np.load(tmp_path / "x.npy")
    kw = cli_to_kwargs(args)
    for volume in (voxray.open(nrrd), voxray.Volume(ball_array, spacing=(1.0, 1.0, 1.5))):
        f = voxray.render(volume, dtype="float32", **kw)
        assert f.shape == (40, 48, 4) and f.dtype == np.float32
        assert np.array_equal(np.asarray(f).view(np.uint32), cli.view(np.uint32)), mode
        u = voxray.render(volume, **kw)
        assert u.dtype == np.uint8 and u.shape == (40, 48, 4)
        # Rust rounds half away from zero (numpy's round is half to even).
        scaled = (np.clip(cli, 0, 1) * np.float32(255)).astype(np.float64)
        expected = np.floor(scaled + 0.5).astype(np.uint8)
        assert np.array_equal(u, expected)
        png = _read_png(tmp_path / "x.png")
        assert np.array_equal(np.asarray(u)[..., :3], png)
    assert (cli[..., 3] > 0).any(), "the ball is in the picture"


def _gpu_or_skip():
    import os

    try:
        voxray.Renderer(voxray.Volume(np.zeros((2, 2, 2), np.uint8)), backend="gpu")
    except RuntimeError as e:
        if os.environ.get("VOXRAY_REQUIRE_GPU", "") not in ("", "0"):
            raise
        print(f"SKIP: no GPU adapter here: {e}")
        pytest.skip(f"no GPU adapter: {e}")


@pytest.mark.parametrize("mode", list(MODE_CASES))
def test_the_same_bytes_as_the_command_line_on_the_gpu(mode, tmp_path, voxray_bin, ball_array):
    """The GPU renderer, from both: the same adapter gives the same bits."""
    _gpu_or_skip()
    nrrd = write_nrrd(tmp_path / "ball.nrrd", ball_array, (1.0, 1.0, 1.5))
    args = MODE_CASES[mode] + ["--size", "48x40", "--backend", "gpu"]
    run_cli(voxray_bin, "render", str(nrrd), "-o", str(tmp_path / "x.npy"), "--quiet", *args)
    cli = np.load(tmp_path / "x.npy")
    f = voxray.render(voxray.open(nrrd), dtype="float32", **cli_to_kwargs(args))
    assert np.array_equal(np.asarray(f).view(np.uint32), cli.view(np.uint32)), mode
    assert (cli[..., 3] > 0).any()


def _read_png(path):
    try:
        from PIL import Image
    except ImportError:
        pytest.skip("Pillow is not installed (to read the CLI's PNG)")
    return np.asarray(Image.open(path).convert("RGB"))


def test_python_values_and_command_line_text_are_the_same(ball_volume):
    text = voxray.render(ball_volume, "composite", window="0:80", size="40x30",
                         background="0.2,0,0", opacity_correction="off", backend="cpu")
    values = voxray.render(ball_volume, "composite", window=(0, 80), size=(40, 30),
                           background=(0.2, 0, 0), opacity_correction=False, backend="cpu")
    assert np.array_equal(text, values)


def test_every_command_line_option_is_an_argument(voxray_bin):
    out = run_cli(voxray_bin, "render", "--help").stdout
    flags = set(re.findall(r"--([a-z][a-z-]+)", out))
    # What says where the volume comes from and where the picture goes is not a render option.
    # Nor is how a file is read in bricks (--bricked and its budget: the Python package renders arrays in memory).
    not_options = {"output", "sample", "quiet", "help", "dims", "type", "spacing", "endian",
                   "offset", "series", "level", "channel", "time",
                   "bricked", "brick", "memory_budget", "level_quality",
                   # A turntable is a sequence of renders (the CLI's), not a render option.
                   "turntable", "fps",
                   # Where the frame is rendered (a Dask cluster: voxray.dask), not how.
                   "dask"}
    # The channels are volumes beside the one rendered: voxray.render takes them (a Renderer holds one volume).
    channel_options = {"labels", "channel_tf", "channel_window", "hide_label", "label_opacity"}
    wanted = {f.replace("-", "_") for f in flags} - not_options - channel_options
    params = set(inspect.signature(voxray.render).parameters)
    assert wanted | channel_options | {"channels"} <= params, sorted(wanted | channel_options - params)
    assert wanted == set(voxray.render_options()), sorted(wanted ^ set(voxray.render_options()))
    renderer = set(inspect.signature(voxray.Renderer.render).parameters)
    assert wanted - {"backend", "threads"} <= renderer


def test_the_sample_starts_from_its_preset_as_the_command_line_does(tmp_path, voxray_bin):
    for extra in ([], ["--mode", "mip"], ["--mode", "composite", "--tf", "grey"]):
        run_cli(voxray_bin, "render", "--sample", "-o", str(tmp_path / "s.npy"), "--quiet",
                "--size", "64x48", "--backend", "cpu", *extra)
        cli = np.load(tmp_path / "s.npy")
        mine = voxray.render(voxray.sample(), size=(64, 48), backend="cpu", dtype="float32",
                             **cli_to_kwargs(extra))
        assert np.array_equal(np.asarray(mine), cli), extra


def test_a_renderer_gives_the_same_frames(ball_volume):
    r = voxray.Renderer(ball_volume, backend="cpu")
    assert r.backend == "cpu" and "CPU" in r.describe()
    for mode in ("xray", "mip", "minip", "composite", "iso"):
        a = r.render(mode, size=(32, 32), azimuth=15)
        b = voxray.render(ball_volume, mode, size=(32, 32), azimuth=15, backend="cpu")
        assert np.array_equal(a, b), mode
    with pytest.raises(TypeError, match="backend"):
        r.render(backend="gpu")


def test_threads_give_the_same_bytes(ball_volume):
    one = voxray.render(ball_volume, "composite", shade=True, size=(50, 40), backend="cpu", threads=1)
    two = voxray.render(ball_volume, "composite", shade=True, size=(50, 40), backend="cpu", threads=2)
    assert np.array_equal(one, two)


def test_a_camera_in_place_of_the_orbit_view(ball_volume):
    cam = voxray.Camera.orbit(ball_volume, azimuth=40, elevation=10, size=(40, 40))
    a = voxray.render(ball_volume, "mip", camera=cam, size=(40, 40), backend="cpu")
    b = voxray.render(ball_volume, "mip", azimuth=40, elevation=10, size=(40, 40), backend="cpu")
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="azimuth"):
        voxray.render(ball_volume, camera=cam, azimuth=3)
    look = voxray.Camera.look_at((60, 40, 80), (14, 12, 18), (0, 1, 0))
    assert voxray.render(ball_volume, "mip", camera=look, size=(20, 20), backend="cpu")[..., 3].any()
    with pytest.raises(ValueError, match="focal point"):
        voxray.Camera.look_at((1, 1, 1), (1, 1, 1))


def test_images_are_arrays_that_display(ball_volume, tmp_path):
    img = voxray.render(ball_volume, "mip", size=(30, 20), backend="cpu")
    assert isinstance(img, voxray.Image) and isinstance(img, np.ndarray)
    png = img._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    img.save(tmp_path / "a.png")
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG"
    assert ball_volume._repr_png_()[:4] == b"\x89PNG"
    assert voxray.TransferFunction.preset("ct-bone")._repr_png_()[:4] == b"\x89PNG"


def test_arrays_and_paths_render_directly(ball_array, tmp_path):
    p = write_nrrd(tmp_path / "b.nrrd", ball_array)
    a = voxray.render(ball_array, "mip", size=(16, 16), backend="cpu")
    b = voxray.render(str(p), "mip", size=(16, 16), backend="cpu")
    assert np.array_equal(a, b)


def test_the_gpu_renders_or_says_why(ball_volume, request):
    import os

    try:
        r = voxray.Renderer(ball_volume, backend="gpu")
    except RuntimeError as e:
        if os.environ.get("VOXRAY_REQUIRE_GPU", "") not in ("", "0"):
            raise
        assert "GPU" in str(e)
        print(f"SKIP: no GPU adapter here: {e}")
        pytest.skip(f"no GPU adapter: {e}")
    assert r.backend == "gpu"
    gpu = r.render("mip", size=(40, 40), dtype="float32")
    cpu = voxray.render(ball_volume, "mip", size=(40, 40), backend="cpu", dtype="float32")
    assert np.abs(np.asarray(gpu) - np.asarray(cpu)).max() < 0.02


def test_clip_planes_and_crop_in_python_values(ball_volume):
    """A plane as four numbers or text, a list of planes, a crop as ranges or
    text: the same picture; a plane that keeps nothing leaves nothing."""
    base = dict(mode="xray", window=(0, 3000), size=(40, 32), backend="cpu", dtype="float32")
    a = voxray.render(ball_volume, clip_plane=(1, 0, 0, 14), crop=((2, 25), (0, 25), (1, 18)), **base)
    b = voxray.render(ball_volume, clip_plane=["1,0,0,14"], crop="2:25,0:25,1:18", **base)
    assert np.array_equal(np.asarray(a), np.asarray(b))
    whole = voxray.render(ball_volume, **base)
    assert not np.array_equal(np.asarray(a), np.asarray(whole))
    two = voxray.render(ball_volume, clip_plane=[(1, 0, 0, 14), (0, 1, 0, 10)], **base)
    assert np.asarray(two)[..., 3].sum() < np.asarray(a)[..., 3].sum()
    gone = voxray.render(ball_volume, clip_plane=(1, 0, 0, -1), **base)
    assert not np.asarray(gone)[..., 3].any()


def test_cap_lights_a_cut_and_is_refused_where_it_does_nothing(ball_volume):
    """cap=True changes a clipped isosurface; outside iso and composite it is refused."""
    # Seen from azimuth 60 the rays run toward −x, so they enter through the plane x < 14.
    base = dict(mode="iso", clip_plane=(1, 0, 0, 14), azimuth=60, size=(32, 32), backend="cpu", dtype="float32")
    open_cut = voxray.render(ball_volume, **base)
    capped = voxray.render(ball_volume, cap=True, **base)
    assert not np.array_equal(np.asarray(open_cut), np.asarray(capped))
    with pytest.raises(ValueError, match="--cap"):
        voxray.render(ball_volume, "mip", cap=True, size=(8, 8))
    with pytest.raises(TypeError, match="--cap must be True or False"):
        voxray.render(ball_volume, cap=1.5, **base)


def test_preintegrated_is_a_composite_switch(ball_volume):
    """preintegrated=True changes a coarse composite, False is the default,
    and outside composite it is refused as the command line refuses it."""
    base = dict(step=2.0, size=(32, 32), backend="cpu", dtype="float32")
    plain = voxray.render(ball_volume, **base)
    off = voxray.render(ball_volume, preintegrated=False, **base)
    pre = voxray.render(ball_volume, preintegrated=True, **base)
    assert np.array_equal(np.asarray(plain), np.asarray(off))
    assert not np.array_equal(np.asarray(plain), np.asarray(pre))
    with pytest.raises(ValueError, match="--preintegrated"):
        voxray.render(ball_volume, "mip", preintegrated=True, **base)
    with pytest.raises(TypeError, match="--preintegrated must be True or False"):
        voxray.render(ball_volume, preintegrated="yes", **base)


def test_channels_and_labels_mix_in_one_ray(ball_array, ball_volume):
    """channels= and labels= mix more volumes of the grid in one ray, as
    ``voxray render --channel FILE --labels FILE`` does; the options say what is wrong."""
    base = dict(size=(32, 32), backend="cpu", dtype="float32", window=(10, 200))
    plain = np.asarray(voxray.render(ball_volume, **base))
    other = np.ascontiguousarray(ball_array[:, :, ::-1])  # the ball mirrored in x
    mixed = np.asarray(voxray.render(ball_volume, channels=[voxray.Volume(other, spacing=(1.0, 1.0, 1.5))],
                                     channel_tf=["viridis"], channel_window=[(10, 200)], **base))
    assert not np.array_equal(plain, mixed)
    seg = (ball_array > 50).astype(np.uint8) * 5
    labelled = np.asarray(voxray.render(ball_volume, labels=voxray.Volume(seg, spacing=(1.0, 1.0, 1.5)),
                                        label_opacity=0.5, **base))
    assert not np.array_equal(plain, labelled)
    hidden = np.asarray(voxray.render(ball_volume, labels=voxray.Volume(seg, spacing=(1.0, 1.0, 1.5)),
                                      hide_label=5, **base))
    assert np.abs(hidden - plain).max() < 1 / 255
    with pytest.raises(ValueError, match="--channel-tf given 1 times"):
        voxray.render(ball_volume, channel_tf=["viridis"], **base)
    with pytest.raises(ValueError, match="one grid"):
        voxray.render(ball_volume, channels=[np.zeros((4, 4, 4), np.uint8)], **base)
    for backend in ("cpu", "auto"):  # a settings error is a ValueError on either renderer
        with pytest.raises(ValueError, match="--mode mip"):
            voxray.render(ball_volume, "mip", labels=voxray.Volume(seg, spacing=(1.0, 1.0, 1.5)), size=(8, 8),
                          backend=backend)
