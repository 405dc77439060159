"""Shared fixtures: the voxray binary (for same-bytes checks against the
command line), the shared data sets, small volumes made here."""

from __future__ import annotations

import os
import pathlib
import subprocess

import numpy as np
import pytest

import voxray

REPO = pathlib.Path(__file__).resolve().parents[3]


def _required(var: str) -> bool:
    return os.environ.get(var, "") not in ("", "0")


def skip_or_fail(reason: str, require_var: str | None = None):
    """Skips with a printed reason, or fails where `require_var`=1 says the
    prerequisite must be there (as the Rust tests do with VOXRAY_REQUIRE_*)."""
    if require_var and _required(require_var):
        pytest.fail(f"{reason} ({require_var}=1 requires it)")
    print(f"SKIP: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def voxray_bin() -> pathlib.Path:
    """The `voxray` binary scripts/test.sh built (VOXRAY_BIN, else the target dir's)."""
    candidates = []
    if os.environ.get("VOXRAY_BIN"):
        candidates.append(pathlib.Path(os.environ["VOXRAY_BIN"]))
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    candidates += [target / "debug" / "voxray", target / "release" / "voxray"]
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    skip_or_fail("no voxray binary (build it with cargo build, or set VOXRAY_BIN)", "VOXRAY_REQUIRE_BIN")


def run_cli(bin: pathlib.Path, *args: str, ok: bool = True) -> subprocess.CompletedProcess:
    out = subprocess.run([str(bin), *args], capture_output=True, text=True, timeout=300)
    if ok:
        assert out.returncode == 0, f"voxray {' '.join(args)}: {out.stderr}"
    return out


@pytest.fixture(scope="session")
def shared_data() -> pathlib.Path:
    """../shared/data (VOXRAY_SHARED_DATA, else beside the repository), as the Rust tests find it."""
    env = os.environ.get("VOXRAY_SHARED_DATA")
    if env:
        p = pathlib.Path(env)
        if not p.is_dir():
            pytest.fail(f"VOXRAY_SHARED_DATA={env} names no folder")
        return p
    for a in [REPO, *REPO.parents]:
        p = a / ".." / "shared" / "data"
        if (p / "volumes").is_dir():
            return p.resolve()
    skip_or_fail("../shared/data is not on this machine (set VOXRAY_SHARED_DATA)", "VOXRAY_REQUIRE_SHARED_DATA")


def ball(n: int = 24, dtype=np.float32) -> np.ndarray:
    """A bright ball in a dark box, (z, y, x), off-centre so that axes matter."""
    z, y, x = np.mgrid[0:n, 0:n + 2, 0:n + 4].astype(np.float32)
    r2 = (x - (n + 4) * 0.55) ** 2 + (y - (n + 2) * 0.45) ** 2 + (z - n * 0.5) ** 2
    v = np.clip(100.0 - r2 * 400.0 / (n * n), 0, None) + 0.1 * x
    return v.astype(dtype)


@pytest.fixture
def ball_array() -> np.ndarray:
    return ball()


@pytest.fixture
def ball_volume(ball_array) -> voxray.Volume:
    return voxray.Volume(ball_array, spacing=(1.0, 1.0, 1.5))


def write_nrrd(path: pathlib.Path, array: np.ndarray, spacing=(1.0, 1.0, 1.0)) -> pathlib.Path:
    """A one-file NRRD of a (z, y, x) array, for the command line to read."""
    names = {"uint8": "uint8", "int8": "int8", "uint16": "uint16", "int16": "int16",
             "uint32": "uint32", "int32": "int32", "float32": "float", "float64": "double"}
    a = np.ascontiguousarray(array)
    z, y, x = a.shape
    header = (
        "NRRD0004\n"
        f"type: {names[a.dtype.name]}\ndimension: 3\nsizes: {x} {y} {z}\n"
        f"spacings: {spacing[0]!r} {spacing[1]!r} {spacing[2]!r}\n"
        "endian: little\nencoding: raw\n\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(a.astype(a.dtype.newbyteorder("<")).tobytes())
    return path
