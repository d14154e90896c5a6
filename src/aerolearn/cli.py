"""The ``aerolearn`` command line: list, show, run and benchmark experiments."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from aerolearn.errors import AerolearnError

DEMO_EXPERIMENT_CANDIDATES = ("nmhe/payload-drop", "pid/circle")


def _cmd_list(args: argparse.Namespace) -> int:
    from aerolearn.experiments.base import describe

    rows = describe()
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:{width}s}  {desc}")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from aerolearn.config import dumps_toml
    from aerolearn.experiments.base import get

    print(dumps_toml(get(args.name).default_config()), end="")
    return 0


def _override_controllers(args: argparse.Namespace) -> str | None:
    """Write a temporary TOML overlay for --controllers on top of --config."""
    if not args.controllers:
        return args.config
    import tempfile

    import tomli_w

    from aerolearn.config import load_toml

    data = load_toml(args.config) if args.config else {}
    data["controllers"] = [c.strip() for c in args.controllers.split(",") if c.strip()]
    fd, path = tempfile.mkstemp(suffix=".toml", prefix="aerolearn-")
    with os.fdopen(fd, "wb") as fh:
        tomli_w.dump(data, fh)
    return path


def _cmd_run(args: argparse.Namespace) -> int:
    from aerolearn.experiments.report import run_experiment

    config = _override_controllers(args)
    try:
        report = run_experiment(
            args.name,
            config_file=config,
            seed=args.seed,
            quick=args.quick,
            repeats=args.repeats,
            out=args.out,
            workers=args.workers,
            address=args.address,
            progress=not args.no_progress,
            resume=args.resume,
        )
    finally:
        if config is not None and config != args.config:
            os.unlink(config)  # the temporary overlay written for --controllers
    print(f"report: {report.resolve()}")
    _print_headline(report.parent / "metrics.json")
    return 0


def _print_headline(metrics_path: Path) -> None:
    doc = json.loads(metrics_path.read_text())
    if any(
        run.get("metrics", run).get("euclidean_error_mean_m") is None
        for run in doc["runs"].values()
    ):
        print(
            "runs: " + ", ".join(doc["runs"]) + " (per-run metrics in report.md and metrics.json)"
        )
        return
    print(f"{'run':14s} {'Euclidean [cm]':>15s} {'z [cm]':>8s} {'exit':>10s}")
    for label, run in doc["runs"].items():
        m = run.get("metrics", run)
        e = m.get("euclidean_error_mean_m")
        z = m.get("z_error_mean_m")
        e = e["mean"] if isinstance(e, dict) else e
        z = z["mean"] if isinstance(z, dict) else z
        status = m.get("exit_status")
        status = (
            status
            if isinstance(status, str)
            else json.dumps(status.get("counts") if status else None)
        )
        print(
            f"{label:14s} {100 * (e or float('nan')):15.2f} {100 * (z or float('nan')):8.2f} {status:>10s}"
        )


def _cmd_demo(args: argparse.Namespace) -> int:
    from aerolearn.experiments.base import names

    available = names()
    name = next(n for n in DEMO_EXPERIMENT_CANDIDATES if n in available)
    args.name = name
    args.config, args.seed, args.repeats, args.workers, args.address = None, 0, 1, 1, None
    args.controllers, args.no_progress, args.resume = None, False, False
    args.quick = bool(getattr(args, "quick", False))
    print(f"aerolearn demo: running {name}")
    return _cmd_run(args)


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "sim":
        from aerolearn.bench.sim import format_table, run_sim_benchmark

        result = run_sim_benchmark(quick=args.quick)
    elif args.what == "ocp":
        from aerolearn.bench.ocp import format_table, run_ocp_benchmark

        result = run_ocp_benchmark(quick=args.quick, out=None)
    elif args.what == "build":
        from aerolearn.bench.build import format_table, run_build_benchmark

        result = run_build_benchmark(quick=args.quick)
    else:
        from aerolearn.bench.flc import format_table, run_flc_benchmark

        result = run_flc_benchmark(quick=args.quick)
    print(format_table(result))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=2, default=float) + "\n")
        print(f"written: {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``aerolearn``."""
    p = argparse.ArgumentParser(prog="aerolearn", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the registered experiments").set_defaults(fn=_cmd_list)
    s = sub.add_parser("show", help="print an experiment's default configuration as TOML")
    s.add_argument("name")
    s.set_defaults(fn=_cmd_show)
    r = sub.add_parser("run", help="run an experiment and write its report")
    r.add_argument("name")
    r.add_argument("--config", help="TOML file overriding any default (unknown keys are errors)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--quick", action="store_true", help="a shortened run (for tests)")
    r.add_argument("--repeats", type=int, default=1, help="repeat with derived seeds; box plots")
    r.add_argument("--out", help="output directory (default runs/<name>)")
    r.add_argument("--workers", type=int, default=1, help="Ray workers (1 = in-process, no Ray)")
    r.add_argument("--address", help="address of an existing Ray cluster")
    r.add_argument(
        "--controllers", help="comma-separated run labels, e.g. flc,sl-flc,nmpc,nmpc-nmhe"
    )
    r.add_argument("--no-progress", action="store_true", help="hide progress bars")
    r.add_argument(
        "--resume", action="store_true", help="resume an interrupted study from DIR/checkpoints"
    )
    r.set_defaults(fn=_cmd_run)
    d = sub.add_parser("demo", help="run the main experiment and print where the report is")
    d.add_argument("--out")
    d.add_argument("--quick", action="store_true")
    d.set_defaults(fn=_cmd_demo)
    b = sub.add_parser("bench", help="benchmarks that report numbers")
    b.add_argument("what", choices=("sim", "ocp", "flc", "build"))
    b.add_argument("--quick", action="store_true")
    b.add_argument("--out", help="write the result as JSON")
    b.set_defaults(fn=_cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``aerolearn`` command."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.fn(args) or 0)
    except AerolearnError as exc:
        print(f"aerolearn: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
