"""``make lint`` runs mypy with unreachable-code warnings: code after a ``return`` cannot land again
(issue 23: ``LearningOptions``' checks sat after a ``return`` in ``recipes.py``)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: the shape of the old ``recipes.py``: a method inserted into the middle of ``__post_init__``
DEAD_CHECK = """
from dataclasses import dataclass


def require(cond: bool, field: str, message: str) -> None:
    if not cond:
        raise ValueError(f"{field}: {message}")


@dataclass(frozen=True)
class Options:
    backend: str | None = None
    force_bound: float | None = None

    def resolved_backend(self) -> str:
        if self.backend is not None:
            return self.backend
        return "casadi-rti"
        require(self.force_bound is None or self.force_bound > 0, "force_bound", "positive")
"""


def test_the_type_checker_is_configured_with_unreachable_warnings_everywhere():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    mypy = cfg["tool"]["mypy"]
    assert mypy["warn_unreachable"] is True and mypy["files"] == ["src/aerolearn"]
    assert not mypy.get("strict"), "basic mode"
    for o in cfg["tool"]["mypy"].get("overrides", []):
        assert "unreachable" not in o.get("disable_error_code", []), o["module"]
        assert "warn_unreachable" not in o and "ignore_errors" not in o, o["module"]
    assert any(d.startswith("mypy") for d in cfg["project"]["optional-dependencies"]["dev"])
    assert "$(BIN)/mypy" in (ROOT / "Makefile").read_text().split("lint:", 1)[1].split("\n\n")[0]


def test_no_module_keeps_relaxed_error_codes():
    # issue 24: the whole package passes the checker with no per-module relaxation; a module may
    # not be added back (fix its types instead)
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    modules = [m for o in cfg["tool"]["mypy"].get("overrides", []) for m in o["module"]]
    assert modules == [], modules


def test_mypy_flags_a_check_after_a_return(tmp_path):
    pytest.importorskip("mypy")
    src = tmp_path / "dead.py"
    src.write_text(DEAD_CHECK)
    proc = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"), str(src)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "dead.py:19: error: Statement is unreachable  [unreachable]" in proc.stdout
    fixed = DEAD_CHECK.replace(
        '        return "casadi-rti"\n',
        '        return "casadi-rti"\n\n    def check(self) -> None:\n',
    )
    src.write_text(fixed)
    ok = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"), str(src)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert ok.returncode == 0, ok.stdout
