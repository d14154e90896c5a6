"""Every experiment flies acados by default where it loads, and the report says which backend flew."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from aerolearn.ocp import acados_available


@pytest.mark.parametrize(
    ("args", "label"),
    [
        # the label whose backend is checked alone (the experiment's nmpc run adds nothing here)
        (["nmhe/payload-drop", "--controllers", "nmpc-nmhe"], "nmpc-nmhe"),
        (["slflc/mass-variation", "--controllers", "sl-flc,nmpc-nmhe"], "nmpc-nmhe"),
    ],
)
def test_fresh_process_flies_the_default_backend_and_names_it(tmp_path, args, label):
    cmd = [sys.executable, "-m", "aerolearn.cli", "run", *args, "--quick", "--no-progress"]
    proc = subprocess.run(
        [*cmd, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    run = json.loads((tmp_path / "metrics.json").read_text())["runs"][label]
    ok, _ = acados_available()
    expected = "acados" if ok else "casadi-rti"
    assert run["backend"] == expected
    report = (tmp_path / "report.md").read_text()
    assert f"{label} {expected}" in report
    if not ok:
        assert "acados unavailable" in report
