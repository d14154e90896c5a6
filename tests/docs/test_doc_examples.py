"""The Python examples of the documentation run as written (each in a fresh folder)."""

from __future__ import annotations

import re
import runpy
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
#: documents whose ```python blocks are complete programs
RUNNABLE = ("experiments.md", "learn-from-log.md")


def _examples() -> list[tuple[str, int, str]]:
    out = []
    for name in RUNNABLE:
        text = (DOCS / name).read_text()
        for i, m in enumerate(re.finditer(r"```python\n(.*?)```", text, re.S)):
            out.append((name, i, m.group(1)))
    return out


@pytest.mark.parametrize(("doc", "index", "code"), _examples(), ids=lambda v: str(v)[:20])
def test_documentation_example_runs(doc, index, code, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", list(sys.path))
    modules = set(sys.modules)
    script = tmp_path / "example.py"
    script.write_text(code)
    try:
        runpy.run_path(str(script), run_name="__main__")
    finally:
        for mod in set(sys.modules) - modules:
            if mod.startswith("mypkg"):
                del sys.modules[mod]
    out = capsys.readouterr().out
    assert out.strip(), f"{doc} example {index} printed nothing"
    # every flight the examples print ended well
    assert "crash" not in out and "fly-away" not in out


def test_the_examples_are_found():
    assert len(_examples()) >= 2
