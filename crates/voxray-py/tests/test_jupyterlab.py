"""End to end: voxray.Widget in JupyterLab in headless Chromium (Debian's
chromium, driven by playwright-core from npm): a drag across the picture
changes it. Skips with the reason where JupyterLab, node, playwright-core or
chromium is missing (VOXRAY_REQUIRE_E2E=1 makes that a failure)."""

from __future__ import annotations

import importlib.util
import json
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

from conftest import skip_or_fail

# drive.mjs and its node_modules: where scripts/test.sh put them (outside the clone), else beside this file.
E2E = pathlib.Path(os.environ.get("VOXRAY_E2E_DIR") or pathlib.Path(__file__).with_name("e2e"))


def _prerequisites():
    chromium = os.environ.get("CHROMIUM", "/usr/bin/chromium")
    missing = []
    if importlib.util.find_spec("jupyterlab") is None:
        missing.append("jupyterlab (pip)")
    if shutil.which("node") is None:
        missing.append("node")
    if not (E2E / "node_modules" / "playwright-core").is_dir():
        missing.append("playwright-core (npm ci, as scripts/test.sh runs it)")
    if not os.access(chromium, os.X_OK):
        missing.append(f"chromium at {chromium} (apt-get install chromium)")
    if missing:
        skip_or_fail("the JupyterLab test needs " + ", ".join(missing), "VOXRAY_REQUIRE_E2E")
    return chromium


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_drag_turns_the_volume_in_jupyterlab(tmp_path):
    chromium = _prerequisites()
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(
        "import voxray\nw = voxray.Widget(voxray.sample(), backend='cpu', size=(256, 256))\nw")]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, tmp_path / "e2e.ipynb")
    port, token = _free_port(), "voxray-e2e"
    env = dict(os.environ)
    env.update(JUPYTER_CONFIG_DIR=str(tmp_path / "cfg"), JUPYTER_RUNTIME_DIR=str(tmp_path / "run"),
               JUPYTERLAB_WORKSPACES_DIR=str(tmp_path / "ws"), JUPYTERLAB_SETTINGS_DIR=str(tmp_path / "settings"))
    log = open(tmp_path / "lab.log", "w")
    lab = subprocess.Popen(
        [sys.executable, "-m", "jupyterlab", "--no-browser", "--allow-root", f"--port={port}", "--ip=127.0.0.1",
         f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={tmp_path}",
         "--LabApp.news_url=", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"],
        stdout=log, stderr=subprocess.STDOUT, env=env, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/api/status?token={token}", timeout=2)
                break
            except OSError:
                if lab.poll() is not None or time.monotonic() > deadline:
                    pytest.fail("JupyterLab did not start:\n" + (tmp_path / "lab.log").read_text()[-3000:])
                time.sleep(0.5)
        url = f"http://127.0.0.1:{port}/lab/tree/e2e.ipynb?token={token}"
        shot = tmp_path / "lab.png"
        out = subprocess.run(["node", str(E2E / "drive.mjs"), url, str(shot)], capture_output=True, text=True,
                             timeout=400, env={**os.environ, "CHROMIUM": chromium}, cwd=E2E)
        assert out.returncode == 0, out.stderr
        r = json.loads(out.stdout.strip().splitlines()[-1])
        assert "failure" not in r, r["failure"] + "\n" + (tmp_path / "lab.log").read_text()[-3000:]
        print(f"JupyterLab: frame {r['frameBefore']} -> {r['frameAfter']}, picture {r['before']} -> {r['after']}")
        assert r["before"]["w"] == 256 and r["before"]["sum"] > 0, "the first frame shows the volume"
        assert r["frameAfter"] > r["frameBefore"] + 1, "frames while moving, then the full frame"
        assert r["after"] != r["before"], "the drag changed the picture"
        assert r["after"]["w"] == 256, "the full frame at full size"
        assert not r["error"]
    finally:
        lab.terminate()
        try:
            lab.wait(timeout=20)
        except subprocess.TimeoutExpired:
            lab.kill()
        log.close()
