"""The documentation site builds with ``mkdocs build --strict`` and no warning at all."""

from __future__ import annotations

import importlib
import importlib.util
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

needs_mkdocs = pytest.mark.skipif(
    importlib.util.find_spec("mkdocs") is None
    or importlib.util.find_spec("mkdocstrings_handlers") is None,
    reason="mkdocs / mkdocstrings are not installed (pip install 'aerolearn[docs]')",
)


@pytest.mark.slow  # a release check (make test-slow, make docs): the whole site, about 12 s of CPU
@needs_mkdocs
def test_site_builds_strict_without_warnings(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    env["NO_MKDOCS_2_WARNING"] = "1"  # mkdocs-material's banner about its successor
    site = tmp_path / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    log = done.stdout + done.stderr
    assert done.returncode == 0, log
    warnings = [ln for ln in log.splitlines() if re.match(r"\s*(WARNING|ERROR)\b", ln)]
    assert not warnings, "\n".join(warnings)

    # the pages carry what they promise: measured figures and the API entries
    tutorial = (site / "nmhe" / "index.html").read_text()
    assert "figures/nmhe-payload-drop-estimates.png" in tutorial
    for fig in re.findall(r'src="\.\./(figures/[^"]+\.png)"', tutorial):
        assert (site / fig).is_file(), fig
    api = (site / "api" / "ocp" / "index.html").read_text()
    assert 'id="aerolearn.ocp.build_solver"' in api
    assert 'id="aerolearn.ocp.builders.tracking_ocp"' in api


#: the subpackages (and modules) with a page of their own in the API reference
API = ("models", "ocp", "control", "estimation", "learning", "sim", "scenarios", "recipes")
API += ("tuning", "io", "envs", "experiments")


def test_every_public_module_has_its_api_section():
    missing = []
    for name in API:
        page = (ROOT / "docs" / "api" / f"{name}.md").read_text()
        mod = importlib.import_module(f"aerolearn.{name}")
        subs = [i.name for i in pkgutil.iter_modules(getattr(mod, "__path__", []))]
        for sub in (f"aerolearn.{name}", *(f"aerolearn.{name}.{s}" for s in subs)):
            if not sub.rsplit(".", 1)[1].startswith("_") and f"::: {sub}\n" not in page:
                missing.append(sub)
    assert not missing, f"modules without an API section: {missing}"


def test_the_hook_shows_docstring_text_as_descriptions():
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    html = (
        "<b><code>seed</code></b> (<code>base seed; see :func:`~aerolearn.parallel.derive_seed`"
        '</code>, default: <code>0</code>) – <div class="doc-md-description"></div>'
        "<p>A :class:<code>~aerolearn.log.Log</code> and :mod:<code>aerolearn.io</code></p>"
    )
    out = hooks.on_page_content(html)
    assert "– base seed; see <code>derive_seed</code> (default: <code>0</code>)" in out
    assert "<p>A <code>Log</code> and <code>aerolearn.io</code></p>" in out
    assert ":func:" not in out and ":class:" not in out


def test_every_figure_is_measured_shown_and_captioned():
    import json

    spec = importlib.util.spec_from_file_location("gen_figures", ROOT / "docs" / "gen_figures.py")
    gen_figures = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen_figures)

    figures = ROOT / "docs" / "figures"
    records = {r["file"]: r for r in json.loads((figures / "figures.json").read_text())}
    files = {p.name for p in figures.glob("*.png")}
    assert files and files == set(records), "docs/figures and figures.json disagree"
    shown = {}
    for page in (ROOT / "docs").glob("*.md"):
        text = page.read_text()
        for m in re.finditer(r"!\[[^\]]*\]\(figures/([^)]+\.png)\)\n\n\*(.*?)\*\n", text, re.S):
            shown[m.group(1)] = (page.name, m.group(2))
    assert set(shown) == files, f"figures not shown with a caption: {files - set(shown)}"
    for name, (page, caption) in shown.items():
        rec = records[name]
        assert rec["command"] in caption, f"{page}: the caption of {name} names no command"
        if rec.get("experiment") in gen_figures.FROM_RUN:  # a full run, copied with --from-run
            assert not rec["quick"] and rec["wall_s"] and rec["source"], rec
            assert "full run" in caption, f"{page}: the caption of {name} does not say full run"
            continue
        if rec["quick"]:
            assert rec["command"].endswith("--quick --seed 0"), rec
            assert "quick run" in caption, f"{page}: the caption of {name} does not say it is quick"
        else:  # a measured full run (e.g. the PPO training): the caption says so
            assert "full run" in caption, f"{page}: the caption of {name} does not say it is full"
            assert rec["seed"] == 0 and rec["wall_s"] > 0, rec
