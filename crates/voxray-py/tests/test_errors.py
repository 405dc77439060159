"""The command line's bad-input cases (crates/voxray-cli/tests/hardening.rs
and cli.rs) through the API: Python exceptions with the CLI's messages,
never a PanicException, never a hang."""

from __future__ import annotations

import time

import numpy as np
import pytest

import voxray
from conftest import run_cli

S = voxray.sample()

# (render() options, the exception, text the message holds): the CLI's
# `refused(&["render", "--sample", ...], needle)` cases.
BAD = [
    (dict(azimuth=float("nan")), ValueError, "azimuth"),
    (dict(elevation=float("inf")), ValueError, "elevation"),
    (dict(step=1e-30), ValueError, "step size"),
    (dict(step=float("nan")), ValueError, "step size"),
    (dict(mode="iso", iso=float("nan")), ValueError, "isovalue"),
    (dict(zoom=float("inf")), ValueError, "zoom"),
    (dict(zoom=0), ValueError, "zoom"),
    (dict(fov=float("nan")), ValueError, "field of view"),
    (dict(alpha_exponent=float("nan")), ValueError, "alpha exponent"),
    (dict(early_termination=float("nan")), ValueError, "early termination"),
    (dict(shade=True, shininess=float("nan")), ValueError, "shininess"),
    (dict(shade=True, ambient=-1), ValueError, "ambient"),
    (dict(mode="mip", window="nan:3"), ValueError, "--window"),
    (dict(mode="mip", window=(float("nan"), 3)), ValueError, "--window"),
    (dict(size="0x5"), ValueError, "--size"),
    (dict(size=(20000, 20000)), ValueError, "--size"),
    (dict(window="5:1"), ValueError, "--window"),
    (dict(step=0), ValueError, "step"),
    (dict(tf="no-such-preset"), ValueError, "unknown transfer function"),
    (dict(tf="missing.json"), FileNotFoundError, "missing.json"),
    (dict(mode="nosuch"), ValueError, "--mode"),
    # Options that would do nothing in the mode are refused.
    (dict(mode="mip", shade=True), ValueError, "--shade"),
    (dict(mode="xray", iso=3), ValueError, "--iso"),
    (dict(mode="composite", iso_color="1,0,0"), ValueError, "--iso-color"),
    (dict(mode="composite", clip_range="1:2"), ValueError, "--clip-range"),
    (dict(mode="mip", alpha_exponent=2), ValueError, "--alpha-exponent"),
    (dict(mode="iso", opacity_correction="off"), ValueError, "--opacity-correction"),
    (dict(mode="mip", early_termination=0.5), ValueError, "--early-termination"),
    (dict(mode="mip", specular=0.5), ValueError, "--specular"),
    (dict(backend="gpu", threads=2), ValueError, "--threads"),
    (dict(threads=0), ValueError, "--threads"),
    (dict(backend="tpu"), ValueError, "--backend"),
    (dict(view="sideways"), ValueError, "--view"),
    (dict(background="2,0,0"), ValueError, "--background"),
    (dict(jitter=-1), ValueError, "--jitter"),
    (dict(clip_plane="0,0,0,1"), ValueError, "--clip-plane"),
    (dict(clip_plane=(1, 0, 0)), ValueError, "--clip-plane"),
    (dict(clip_plane=[(1, 0, 0, 1)] * 7), ValueError, "clip planes: at most 6"),
    (dict(crop="0:10,5:2,0:3"), ValueError, "--crop"),
    (dict(crop=((0, 10), (0, 5))), TypeError, "--crop"),
    (dict(crop="0:10,0:5,0:999"), ValueError, "crop: the z range"),
    # Python types the command line cannot be given.
    (dict(step="fast"), ValueError, "--step"),
    (dict(step=[1]), TypeError, "--step"),
    (dict(size=3.5), TypeError, "--size"),
    (dict(window=object()), TypeError, "--window"),
    (dict(shade="yes"), TypeError, "--shade"),
    (dict(dtype="float64"), ValueError, "dtype"),
    (dict(camera="front"), TypeError, "camera"),
]


@pytest.mark.parametrize("options,exc,needle", BAD, ids=[repr(b[0]) for b in BAD])
def test_bad_input_is_refused_with_the_command_lines_message(options, exc, needle):
    t = time.monotonic()
    opts = {"size": (16, 16), "backend": "cpu", **options}
    with pytest.raises(exc) as e:
        voxray.render(S, **opts)
    assert needle in str(e.value), str(e.value)
    assert type(e.value).__name__ != "PanicException"
    assert time.monotonic() - t < 20


def test_the_messages_are_the_command_lines(tmp_path, voxray_bin):
    for flags, options in [
        (["--window", "5:1"], dict(window="5:1")),
        (["--mode", "mip", "--shade"], dict(mode="mip", shade=True)),
        (["--step", "0"], dict(step=0)),
        (["--tf", "nosuch"], dict(tf="nosuch")),
        (["--zoom", "0"], dict(zoom=0)),
    ]:
        out = run_cli(voxray_bin, "render", "--sample", "-o", str(tmp_path / "x.png"), "--size", "8x8",
                      *flags, ok=False)
        assert out.returncode != 0
        with pytest.raises(ValueError) as e:
            voxray.render(S, size=(8, 8), backend="cpu", **options)
        assert out.stderr.strip() == f"voxray: error: {e.value}", (flags, out.stderr)


def test_unknown_arguments_are_type_errors():
    with pytest.raises(TypeError):
        voxray.render(S, colour="red")


def test_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        voxray.open(tmp_path / "missing.nrrd")
    text = tmp_path / "notes.txt"
    text.write_text("this is not a volume\n")
    with pytest.raises(ValueError, match="notes.txt"):
        voxray.open(text)
    raw = tmp_path / "scan.raw"
    raw.write_bytes(bytes(1000))
    with pytest.raises(ValueError, match="--dims"):
        voxray.open(raw)
    with pytest.raises(ValueError, match="--dims"):
        voxray.open(raw, type="u8")
    with pytest.raises(ValueError, match="--type"):
        voxray.open(raw, dims=(10, 10, 10))
    with pytest.raises(ValueError, match="--dims"):
        voxray.open(raw, dims="10,0,10", type="u8")
    with pytest.raises(ValueError, match="--type"):
        voxray.open(raw, dims="10,10,10", type="u64")
    with pytest.raises(ValueError, match="scan.raw"):
        voxray.open(raw, dims=(10, 10, 11), type="u8")
    with pytest.raises(ValueError, match="--endian"):
        voxray.open(raw, dims=(10, 10, 10), type="u8", endian="middle")
    v = voxray.open(raw, dims=(10, 10, 10), type=np.uint8, spacing=(1, 2, 3))
    assert v.dims == (10, 10, 10) and v.spacing == (1.0, 2.0, 3.0)


def test_a_header_whose_data_file_is_a_device_fails_at_once(tmp_path):
    for name, data_file in [("zero.nhdr", "/dev/zero"), ("folder.nhdr", "/tmp")]:
        p = tmp_path / name
        p.write_text("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4096 4096 4096\nencoding: raw\n"
                     f"data file: {data_file}\n")
        t = time.monotonic()
        with pytest.raises(ValueError) as e:
            voxray.open(p)
        assert name in str(e.value) and data_file in str(e.value)
        assert time.monotonic() - t < 10


def test_bad_arrays():
    with pytest.raises(ValueError, match="3-D"):
        voxray.Volume(np.zeros((4, 4)))
    with pytest.raises(TypeError, match="int64"):
        voxray.Volume(np.zeros((4, 4, 4), dtype=np.int64))
    with pytest.raises(TypeError, match="complex"):
        voxray.Volume(np.zeros((4, 4, 4), dtype=np.complex64))
    with pytest.raises(ValueError, match="spacing"):
        voxray.Volume(np.zeros((4, 4, 4), np.uint8), spacing=(1, 0, 1))
    with pytest.raises(ValueError, match="spacing"):
        voxray.Volume(np.zeros((4, 4, 4), np.uint8), spacing=(1, 1))
    with pytest.raises(ValueError, match="unit vectors"):
        voxray.Volume(np.zeros((4, 4, 4), np.uint8), directions=[[2, 0, 0], [0, 1, 0], [0, 0, 1]])
    tiny = voxray.Volume(np.zeros((1, 4, 4), np.uint8))
    with pytest.raises(ValueError):
        voxray.render(tiny, backend="cpu", size=(8, 8))
