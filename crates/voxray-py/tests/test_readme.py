"""README's Python example runs as written and renders the picture beside it
(docs/python-mip.png), so neither can drift from the package."""

from __future__ import annotations

import contextlib
import io
import os
import re

import numpy as np

from conftest import REPO


def test_the_readme_example_renders_its_picture(tmp_path):
    from PIL import Image

    text = (REPO / "README.md").read_text()
    section = text.split("## Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len(code.strip().splitlines()) <= 5, "a five-line example"
    (tmp_path / "docs").mkdir()
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    assert out.getvalue().strip() == "(400, 640, 4) uint8", out.getvalue()
    mine = np.asarray(Image.open(tmp_path / "docs" / "python-mip.png").convert("RGBA"), np.int16)
    shown = np.asarray(Image.open(REPO / "docs" / "python-mip.png").convert("RGBA"), np.int16)
    assert mine.shape == shown.shape == (400, 640, 4)
    # The example's backend is "auto": the GPU where there is one, within the
    # renderers' agreement of the CPU's picture that README shows.
    diff = np.abs(mine - shown)
    assert diff.mean() < 1.0 and np.percentile(diff, 99.9) <= 8, (diff.mean(), diff.max())
