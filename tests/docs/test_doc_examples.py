"""The code examples of the documentation run as written.

Every page under ``docs/`` is a session: its fenced blocks run in document order in one fresh
folder, so a later block may use the files an earlier one wrote.

- a block with a ``title="FILE"`` attribute (```` ```toml title="myquad.toml" ````) is a file the
  page shows: it is written to ``FILE`` and not run;
- a ```` ```python ```` block is run as a script (it must print something, and no flight it
  prints may have crashed or flown away);
- a ```` ```bash ```` block is run with ``bash -e`` and the ``aerolearn`` command of this Python
  environment (keep these to ``--quick`` runs); ```` ```sh ```` blocks are illustrations (full
  runs, ``make``) and are not run;
- a block right after a ``<!-- not-run ... -->`` comment is not run (keep these rare: they need
  something the project does not ship, such as a flight log of your own).
"""

from __future__ import annotations

import os
import re
import runpy
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
FENCE = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```\s*$", re.S | re.M)
NOT_RUN = re.compile(r"<!--\s*not-run\b[^>]*-->\s*$")
TITLE = re.compile(r'title="([^"]+)"')


@dataclass(frozen=True)
class Block:
    """One fenced block of a page."""

    lang: str
    code: str
    line: int
    file: str | None = None  # write the block to this file instead of running it
    run: bool = True


def blocks(page: Path) -> list[Block]:
    """The fenced blocks of ``page``, in document order."""
    text = page.read_text()
    out = []
    for m in FENCE.finditer(text):
        lang, attrs, code = m.group(1), m.group(2), m.group(3)
        title = TITLE.search(attrs)
        line = text.count("\n", 0, m.start()) + 1
        marked = bool(NOT_RUN.search(text[: m.start()]))
        out.append(Block(lang, code, line, title.group(1) if title else None, not marked))
    return out


def _runnable(b: Block) -> bool:
    return b.run and b.file is None and b.lang in ("python", "bash")


def _pages() -> list[Path]:
    return sorted(p for p in DOCS.glob("*.md") if any(_runnable(b) for b in blocks(p)))


def _run_python(code: str, tmp_path: Path, capsys) -> str:
    script = tmp_path / "example.py"
    script.write_text(code)
    modules = set(sys.modules)
    path = list(sys.path)
    try:
        runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.path[:] = path
        for name in set(sys.modules) - modules:  # modules the example wrote itself
            mod_file = getattr(sys.modules[name], "__file__", None) or ""
            if mod_file.startswith(str(tmp_path)):
                del sys.modules[name]
    return capsys.readouterr().out


def _run_bash(code: str, tmp_path: Path) -> str:
    bindir = Path(sys.executable).parent
    if shutil.which("aerolearn", path=str(bindir)) is None:
        pytest.skip(f"no aerolearn command next to {sys.executable} (install the package)")
    env = dict(os.environ)
    env["PATH"] = f"{bindir}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    env["AEROLEARN_NO_PROGRESS"] = "1"
    done = subprocess.run(
        ["bash", "-e", "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, f"exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.mark.parametrize("page", _pages(), ids=lambda p: p.name)
def test_documentation_examples_run(page, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for b in blocks(page):
        where = f"{page.name}:{b.line}"
        if b.file is not None:
            target = tmp_path / b.file
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(b.code)
            continue
        if not _runnable(b):
            continue
        if b.lang == "python":
            out = _run_python(b.code, tmp_path, capsys)
        else:
            out = _run_bash(b.code, tmp_path)
        assert out.strip(), f"{where}: the example printed nothing"
        # every flight the examples print ended well
        assert "crash" not in out and "fly-away" not in out, f"{where}:\n{out}"


def test_the_examples_are_found():
    pages = {p.name for p in _pages()}
    assert {"index.md", "experiments.md", "own-drone.md", "nmhe.md"} <= pages
    langs = {b.lang for p in _pages() for b in blocks(p) if _runnable(b)}
    assert langs == {"python", "bash"}
    # the files a page shows are written, not run
    own = blocks(DOCS / "own-drone.md")
    assert {b.file for b in own if b.file} == {"myquad.toml", "myquad-drop.toml"}


def test_not_run_blocks_stay_rare():
    skipped = [(p.name, b.line) for p in DOCS.glob("*.md") for b in blocks(p) if not b.run]
    assert len(skipped) <= 3, f"too many blocks marked not-run: {skipped}"
