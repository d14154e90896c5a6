"""The wheel: `python -m build` makes it; a fresh venv installs it and runs the CLI without torch/Ray."""

import json
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_wheel_installs_into_a_fresh_venv_and_runs(tmp_path):
    pytest.importorskip("build")
    dist = tmp_path / "dist"
    # --no-isolation: build with this environment's setuptools (no download of a build env)
    subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist)],
        cwd=REPO,
        check=True,
        capture_output=True,
    )
    wheels = list(dist.glob("aerolearn-*.whl"))
    assert len(wheels) == 1
    from aerolearn import __version__

    assert f"aerolearn-{__version__}-" in wheels[0].name
    env = tmp_path / "venv"
    venv.create(env, with_pip=True, system_site_packages=False)
    py, exe = env / "bin" / "python", env / "bin" / "aerolearn"
    # a clean environment: a PYTHONPATH to the sources would make pip think aerolearn is installed
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}

    def run(*args, **kw):
        return subprocess.run(list(args), env=clean, **kw)

    run(py, "-m", "pip", "install", "-q", str(wheels[0]), check=True)
    files = run(py, "-m", "pip", "show", "-f", "aerolearn", capture_output=True, text=True).stdout
    assert "aerolearn/io/ulog.py" in files and "vehicles/quad-m100.toml" in files
    out = run(exe, "--version", check=True, capture_output=True, text=True).stdout
    assert out.strip() == f"aerolearn {__version__}"
    listing = run(exe, "list", check=True, capture_output=True, text=True).stdout
    assert "pid/circle" in listing
    out_dir = tmp_path / "run"
    r = run(
        exe, "run", "pid/circle", "--quick", "--out", str(out_dir), capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stderr  # not a terminal: plain progress lines
    doc = json.loads((out_dir / "metrics.json").read_text())
    assert doc["runs"] and doc["quick"] is True
    # the default install has neither torch nor Ray, and --workers 2 says what is missing
    for mod in ("torch", "ray"):
        r = run(py, "-c", f"import {mod}", capture_output=True)
        assert r.returncode != 0, f"{mod} should not be in the default install"
    args = ["--quick", "--repeats", "2", "--workers", "2", "--out", str(out_dir)]
    r = run(exe, "run", "pid/circle", *args, capture_output=True, text=True)
    assert r.returncode == 2 and "aerolearn[ray]" in r.stderr
