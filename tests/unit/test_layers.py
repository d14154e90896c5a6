"""The layers contract (pyproject.toml, ``[tool.importlinter]``) holds, and it catches an upward import.

The checker runs on a copy of the package so that an import can be added to it deliberately: a
controller importing the experiments layer, at the top of a module and inside a function (the
contract counts function-local imports as well).
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("importlinter")

ROOT = Path(__file__).resolve().parents[2]
LINT = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"


def _copy(tmp_path: Path) -> Path:
    """The package's sources and the project file, copied under ``tmp_path``."""
    shutil.copytree(
        ROOT / "src" / "aerolearn",
        tmp_path / "src" / "aerolearn",
        ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.c", "*.o"),
    )
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def _lint(tree: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    return subprocess.run(
        [sys.executable, "-c", LINT, "--no-cache", "--config", str(tree / "pyproject.toml")],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _lint_with(tmp_path: Path, code: str) -> subprocess.CompletedProcess[str]:
    """The checker's run on a copy of the package whose control/pid.py ends with ``code``."""
    tree = _copy(tmp_path)
    pid = tree / "src" / "aerolearn" / "control" / "pid.py"
    pid.write_text(pid.read_text() + code)
    return _lint(tree)


def test_the_package_keeps_its_layers(tmp_path):
    out = _lint(_copy(tmp_path))
    assert out.returncode == 0, out.stdout + out.stderr
    assert "Contracts: 2 kept, 0 broken." in out.stdout


def test_a_controller_importing_the_experiments_breaks_the_layers(tmp_path):
    out = _lint_with(tmp_path, "\nfrom aerolearn.experiments import metrics  # noqa\n")
    assert out.returncode == 1, out.stdout
    assert "aerolearn.control is not allowed to import aerolearn.experiments" in out.stdout
    assert "aerolearn.control.pid -> aerolearn.experiments.metrics" in out.stdout


def test_a_function_local_upward_import_counts(tmp_path):
    code = "\n\ndef _late():\n    from aerolearn.replay import replay\n\n    return replay\n"
    out = _lint_with(tmp_path, code)
    assert out.returncode == 1, out.stdout
    assert "aerolearn.control.pid -> aerolearn.replay" in out.stdout


def test_a_controller_reaching_into_the_simulator_breaks_its_contract(tmp_path):
    # the layers alone would allow it (sim is below control); the second contract does not
    out = _lint_with(tmp_path, "\nfrom aerolearn.sim import plant  # noqa\n")
    assert out.returncode == 1, out.stdout
    assert "aerolearn.control.pid -> aerolearn.sim.plant" in out.stdout


def test_the_experiments_import_aerolearn_only_at_their_top():
    # the registry's late catalog load was the last function-local import hiding a cycle: the
    # lookups now live in experiments.catalog, which imports every experiment at its top
    late = []
    for path in sorted((ROOT / "src" / "aerolearn" / "experiments").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                for inner in ast.walk(node):
                    mod = inner.module if isinstance(inner, ast.ImportFrom) else None
                    names = [a.name for a in inner.names] if isinstance(inner, ast.Import) else []
                    if (mod or "").startswith("aerolearn") or any(
                        n.startswith("aerolearn") for n in names
                    ):
                        late.append(f"{path.relative_to(ROOT)}:{inner.lineno}")
    assert not late, late


def test_the_catalog_imports_every_module_that_registers_an_experiment():
    from aerolearn.experiments import base, catalog

    pkg = ROOT / "src" / "aerolearn" / "experiments"
    registering = {
        ".".join(p.relative_to(ROOT / "src").with_suffix("").parts)
        for p in pkg.rglob("*.py")
        if "\n@register\n" in p.read_text()
    }
    assert registering == {m.__name__ for m in catalog.MODULES}
    # the shipped experiments (tests may register their own beside them)
    shipped = {n: c.__module__ for n, c in base._REGISTRY.items() if c.__module__ in registering}
    assert len(shipped) >= 24 and set(shipped) <= set(catalog.names())
    # each lives in its chapter's package, named after its registry prefix
    for name, mod in shipped.items():
        prefix = name.split("/")[0]
        if prefix != "scenario":
            assert mod.startswith(f"aerolearn.experiments.{prefix}."), (name, mod)
