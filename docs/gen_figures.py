"""Measure the documentation's figures: run experiments in quick mode and copy chosen PNGs.

Every figure under ``docs/figures/`` comes from a run of this script, never drawn by hand::

    nice -n 10 python docs/gen_figures.py            # all of them (several minutes)
    nice -n 10 python docs/gen_figures.py --only nmhe/payload-drop
    python docs/gen_figures.py --list                # what would be run
    python docs/gen_figures.py --from-run runs/campaign-cells \
        --command "aerolearn run faults/campaign --config cells.toml --workers 2"

A figure of a run too long for this script (:data:`FROM_RUN`: the fault campaign at N = 10) is
copied from that run's report folder with ``--from-run DIR --command CMD`` (the command that made
it, which the record keeps, with ``--wall-s``, ``--load`` and ``--source`` as measured by whoever
ran it).

Each experiment runs as ``aerolearn run NAME --quick --seed 0`` would (through
:func:`aerolearn.experiments.run.run_experiment`), writing its full report under
``runs/docs-figures/``; the chosen figures are copied to ``docs/figures/<name>-<figure>.png`` and
``docs/figures/figures.json`` records, per figure, the command, the seed, the wall time, the
machine's load average, and the aerolearn version and git commit that made it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
RUNS = ROOT / "runs" / "docs-figures"
SEED = 0

#: experiment -> the figures of its report that the documentation shows
CHOSEN: dict[str, tuple[str, ...]] = {
    "nmhe/payload-drop": ("trajectory", "estimates"),
    "nmhe/cascade-square": ("trajectory", "coefficients"),
    "slflc/second-order": ("fig4-1",),
    "slflc/mass-variation": ("z_error", "adaptation"),
    "gp/wind-wall": ("errors", "disturbance"),
    "tuning/train-model": ("learning_curves",),
}

#: experiment -> figures copied from a finished full run (``--from-run``), never run here
FROM_RUN: dict[str, tuple[str, ...]] = {
    "faults/campaign": ("survival",),
    "tuning/calibrate": ("p0_kappa",),
}


def figure_path(name: str, figure: str) -> Path:
    """Where figure ``figure`` of experiment ``name`` lives in the documentation."""
    return FIGURES / f"{name.replace('/', '-')}-{figure}.png"


def source_revision() -> str:
    """The git commit of the tree that made the figures (``+dirty`` if ``src/`` had changes)."""
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "src"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
    except OSError:
        return "unknown"
    return (rev or "unknown") + ("+dirty" if dirty else "")


def shows_data(png: Path) -> bool:
    """Whether a saved figure has any coloured pixel (every data series is drawn in colour)."""
    import matplotlib.image
    import numpy as np

    rgb = matplotlib.image.imread(png)[..., :3]
    return bool(np.any(rgb.max(axis=-1) - rgb.min(axis=-1) > 0.2))


def generate(name: str, figures: tuple[str, ...]) -> list[dict]:
    """Run ``name`` in quick mode and copy ``figures`` of its report; returns their records."""
    from aerolearn import __version__
    from aerolearn.experiments.run import run_experiment

    out = RUNS / name.replace("/", "-")
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    run_experiment(name, seed=SEED, quick=True, out=out, progress=False)
    wall = time.perf_counter() - t0
    records = []
    for fig in figures:
        src = out / f"{fig}.png"
        if not src.exists():
            have = sorted(p.stem for p in out.glob("*.png"))
            raise FileNotFoundError(f"{name} wrote no figure {fig!r}; it wrote {have}")
        if not shows_data(src):
            raise ValueError(f"{name}: figure {fig!r} has no coloured pixel: it shows no data")
        dst = figure_path(name, fig)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
        records.append(
            {
                "file": dst.name,
                "experiment": name,
                "figure": fig,
                "command": f"aerolearn run {name} --quick --seed {SEED}",
                "quick": True,
                "seed": SEED,
                "wall_s": round(wall, 1),
                "load_average_1min_at_start": round(load, 2),
                "aerolearn": __version__,
                "source": source_revision(),
            }
        )
    print(f"{name}: {wall:.0f} s, {', '.join(figures)}", flush=True)
    return records


def copy_from_run(
    name: str,
    figures: tuple[str, ...],
    run: Path,
    command: str,
    wall_s: float | None = None,
    load: float | None = None,
    source: str | None = None,
) -> list[dict]:
    """Copy ``figures`` of the finished run of ``name`` in folder ``run``; returns their records
    (``wall_s``, ``load``, ``source``: the run's wall time, the load average at its start and the
    commit it ran from, as measured by whoever ran it; unset: unknown, and the current commit)."""
    from aerolearn import __version__

    meta = json.loads((run / "metrics.json").read_text())
    if meta.get("experiment") not in (None, name):
        raise ValueError(f"{run} is a run of {meta.get('experiment')!r}, not {name!r}")
    records = []
    for fig in figures:
        src = run / f"{fig}.png"
        if not src.exists() or not shows_data(src):
            raise FileNotFoundError(f"{run}: no figure {fig!r} with data")
        dst = figure_path(name, fig)
        shutil.copyfile(src, dst)
        records.append(
            {
                "file": dst.name,
                "experiment": name,
                "figure": fig,
                "command": command,
                "quick": bool(meta.get("quick", False)),
                "seed": meta.get("seed", SEED),
                "wall_s": None if wall_s is None else round(float(wall_s), 1),
                "load_average_1min_at_start": None if load is None else round(float(load), 2),
                "aerolearn": __version__,
                "source": source or source_revision(),
            }
        )
    return records


def main(argv: list[str] | None = None) -> int:
    """Command line: run every chosen experiment (or ``--only`` some) and record the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", action="append", help="experiment name (repeatable)")
    p.add_argument("--list", action="store_true", help="list the experiments and figures")
    p.add_argument("--from-run", type=Path, help="copy FROM_RUN's figures from this run folder")
    p.add_argument("--command", help="with --from-run: the command that made the run")
    p.add_argument("--wall-s", type=float, help="with --from-run: the run's wall time, s")
    p.add_argument("--load", type=float, help="with --from-run: load average at its start")
    p.add_argument("--source", help="with --from-run: the commit the run was made from")
    args = p.parse_args(argv)
    index = FIGURES / "figures.json"
    if args.from_run is not None:
        if not args.command:
            p.error("--from-run needs --command (the command that made the run)")
        records = json.loads(index.read_text()) if index.exists() else []
        for n in args.only or list(FROM_RUN):
            new = copy_from_run(
                n, FROM_RUN[n], args.from_run, args.command, args.wall_s, args.load, args.source
            )
            files = {r["file"] for r in new}
            records = [r for r in records if r["file"] not in files] + new
        records.sort(key=lambda r: r["file"])
        index.write_text(json.dumps(records, indent=2) + "\n")
        return 0
    names = args.only or list(CHOSEN)
    unknown = [n for n in names if n not in CHOSEN]
    if unknown:
        p.error(f"not a documented experiment: {unknown}; choose from {list(CHOSEN)}")
    if args.list:
        for n in names:
            print(n, ", ".join(CHOSEN[n]))
        return 0
    index = FIGURES / "figures.json"
    records = json.loads(index.read_text()) if index.exists() else []
    for n in names:
        new = generate(n, CHOSEN[n])
        files = {r["file"] for r in new}
        records = [r for r in records if r["file"] not in files] + new
    records.sort(key=lambda r: r["file"])
    index.write_text(json.dumps(records, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
