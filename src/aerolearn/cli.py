"""The ``aerolearn`` command line: list, show, run and benchmark experiments.

Exit statuses: 0 success; 1 ``tune`` found no positively graded weight set; 2 an error in the
request (configuration, usage, an unknown name), printed as one line before anything flies;
3 ``run`` finished and wrote its report, but some runs did not pass (the last line names them;
``--allow-failures`` keeps 0); 4 an artefact could not be written (disk full, or another run holds
the output directory).
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path

from aerolearn.atomic import write_text
from aerolearn.errors import AerolearnError, ConfigError, OutputError

# Each command imports what it runs inside its function (start-up: ``aerolearn --help`` or a
# usage error loads no experiment, solver or matplotlib); these are the CLI's only late imports.

#: ``aerolearn`` exit statuses (see the module docstring)
EXIT_OK, EXIT_NOTHING_FOUND, EXIT_ERROR, EXIT_RUNS_FAILED, EXIT_OUTPUT = 0, 1, 2, 3, 4

DEMO_EXPERIMENT_CANDIDATES = ("nmhe/payload-drop", "pid/circle")


def _cmd_list(args: argparse.Namespace) -> int:
    from aerolearn.experiments.catalog import describe

    rows = describe()
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:{width}s}  {desc}")
    return 0


#: ``aerolearn show labels``: the run labels and their declared computation latencies
SHOW_LABELS = "labels"


def _cmd_show(args: argparse.Namespace) -> int:
    if args.name == SHOW_LABELS:
        _show_labels()
        return 0
    from aerolearn.config_doc import dumps_commented
    from aerolearn.experiments.catalog import get

    if args.name == "profile":
        from aerolearn.sim.profile import profile_table

        print(
            "The 'flight' plant profile (the default of every experiment, scenario and "
            "environment; 'ideal' has none of it):\n"
        )
        print(profile_table())
        return 0
    print(dumps_commented(get(args.name).default_config()), end="")
    return 0


def profile_overlay(config: object, profile: str) -> dict:
    """The ``--config`` overlay that sets every plant profile of ``config`` (an experiment's
    configuration dataclass) to ``profile``: the fields that
    :func:`aerolearn.scenarios.with_profile` changes (each
    :class:`~aerolearn.scenarios.FlightConfig`'s ``profile`` and each field of type
    :class:`~aerolearn.sim.profile.PlantProfile`), with their value under ``profile``."""
    from aerolearn.config import to_mapping
    from aerolearn.scenarios import with_profile
    from aerolearn.sim.profile import PlantProfile

    target = PlantProfile(profile)
    other = next(p for p in PlantProfile if p is not target)
    return _changed(
        to_mapping(with_profile(config, other)), to_mapping(with_profile(config, target))
    )


def _changed(before: object, after: object) -> dict:
    """The entries of the nested mapping ``after`` that differ from ``before``."""
    if not isinstance(before, dict) or not isinstance(after, dict):
        return {}
    out: dict = {}
    for k, v in after.items():
        b = before.get(k)
        if isinstance(v, dict) and isinstance(b, dict):
            sub = _changed(b, v)
            if sub:
                out[k] = sub
        elif v != b:
            out[k] = v
    return out


def _show_labels() -> None:
    """Each run label, its declared computation latency (ms) and the latency's source."""
    from aerolearn.recipes import describe_labels, describe_latencies

    what = dict(describe_labels())
    rows = describe_latencies()
    width = max(len(label) for label, _ in rows)
    pad = " " * (width + 2)
    print(f"{'label':{width}s}  declared computation latency, what the label flies; its source")
    for label, lat in rows:
        desc = what.get(label) or "a label of nmhe/cascade-square"
        print(f"{label:{width}s}  {lat.ms:.1f} ms  {desc}\n{pad}source: {lat.source}")
    print(
        f"{'module:Class':{width}s}  a user's controller class\n{pad}source: its "
        "compute_latency_s attribute (s), else 0"
    )


def _override_controllers(args: argparse.Namespace) -> str | None:
    """Write a temporary TOML overlay for --controllers and --scenario on top of --config."""
    scenario = getattr(args, "scenario", None)
    profile = getattr(args, "profile", None)
    if not args.controllers and not scenario and not profile:
        return args.config
    import tempfile

    import tomli_w

    from aerolearn.config import load_toml

    data = load_toml(args.config) if args.config else {}
    if args.controllers:
        data["controllers"] = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if scenario:
        given = Path(scenario)
        data["scenario"] = str(given.resolve()) if given.exists() else scenario
    if profile:
        from aerolearn.config import merge
        from aerolearn.experiments.catalog import get

        overlay = profile_overlay(get(args.name).default_config(), profile)
        if not overlay:
            raise ConfigError(f"--profile: the experiment {args.name!r} flies no plant")
        data = merge(data, overlay)
    fd, path = tempfile.mkstemp(suffix=".toml", prefix="aerolearn-")
    with os.fdopen(fd, "wb") as fh:
        tomli_w.dump(data, fh)
    return path


def _cmd_run(args: argparse.Namespace) -> int:
    from aerolearn.experiments.run import run_experiment
    from aerolearn.interfaces import ComputeTiming
    from aerolearn.sim.profile import PlantProfile

    if getattr(args, "scenario", None):
        if args.name not in (None, "scenario"):
            raise ConfigError(f"--scenario flies the 'scenario' experiment, not {args.name!r}")
        args.name = "scenario"
    elif args.name is None:
        raise ConfigError("run: name an experiment (aerolearn list) or give --scenario FILE.toml")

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
            compute=ComputeTiming.REALTIME
            if getattr(args, "realtime", False)
            else ComputeTiming.DECLARED,
            beside=PlantProfile(args.beside) if getattr(args, "beside", None) else None,
        )
    finally:
        if config is not None and config != args.config:
            os.unlink(config)  # the temporary overlay written for --controllers
    print(f"report: {report.resolve()}")
    doc = json.loads((report.parent / "metrics.json").read_text())
    _print_headline(doc)
    failed = dict(doc.get("failed_runs") or {})
    total = len(doc["runs"])
    beside = doc.get("beside")
    if beside:  # --beside: the runs on the other profile count too
        prof = beside["profile"]
        failed |= {f"{lab} on {prof}": why for lab, why in beside["failed_runs"].items()}
        total += len(beside["runs"])
        print(f"beside ({prof}): {(report.parent / beside['report']).resolve()}")
    if not failed:
        return EXIT_OK
    line = f"{len(failed)} of {total} runs did not pass: " + "; ".join(
        f"{label} ({why})" for label, why in failed.items()
    )
    if getattr(args, "allow_failures", False):
        print(f"{line} (--allow-failures: exit status 0)")
        return EXIT_OK
    print(line)
    return EXIT_RUNS_FAILED


def _print_headline(doc: dict) -> None:
    flown = [r.get("metrics", r) for r in doc["runs"].values()]
    flown = [m for m in flown if m.get("error") is None]  # a label that raised has no errors
    if not flown or any(m.get("euclidean_error_mean_m") is None for m in flown):
        print(
            "runs: " + ", ".join(doc["runs"]) + " (per-run metrics in report.md and metrics.json)"
        )
        return
    w = max(14, *(len(label) for label in doc["runs"]))
    print(f"{'run':{w}s} {'Euclidean [cm]':>15s} {'z [cm]':>8s} {'exit':>10s}")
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
            f"{label:{w}s} {100 * (e or float('nan')):15.2f} {100 * (z or float('nan')):8.2f} "
            f"{status:>10s}"
        )


def _cmd_demo(args: argparse.Namespace) -> int:
    from aerolearn.experiments.catalog import names

    available = names()
    name = next(n for n in DEMO_EXPERIMENT_CANDIDATES if n in available)
    args.name = name
    args.config, args.seed, args.repeats, args.workers, args.address = None, 0, 1, 1, None
    args.controllers, args.no_progress, args.resume = None, False, False
    args.allow_failures = False
    args.scenario = None
    args.quick = bool(getattr(args, "quick", False))
    print(f"aerolearn demo: running {name}")
    return _cmd_run(args)


def _cmd_bench(args: argparse.Namespace) -> int:
    format_table: Callable[[dict], str]  # each benchmark's own (their parameter names differ)
    if args.what == "sim":
        from aerolearn.bench.sim import format_table, run_sim_benchmark

        result = run_sim_benchmark(quick=args.quick)
    elif args.what == "ocp":
        from aerolearn.bench.ocp import format_table, run_ocp_benchmark

        result = run_ocp_benchmark(quick=args.quick, out=None)
    elif args.what == "gp":
        from aerolearn.bench.gp import format_table, run_gp_benchmark

        result = run_gp_benchmark(quick=args.quick)
    elif args.what == "build":
        from aerolearn.bench.build import format_table, run_build_benchmark

        result = run_build_benchmark(quick=args.quick)
    elif args.what == "long":
        from aerolearn.bench.long import format_table, run_long_benchmark

        result = run_long_benchmark(steps=args.steps, quick=args.quick, trace=not args.no_trace)
    else:
        from aerolearn.bench.flc import format_table, run_flc_benchmark

        result = run_flc_benchmark(quick=args.quick)
    print(format_table(result))
    if args.out:
        write_text(args.out, json.dumps(result, indent=2, default=float) + "\n")
        print(f"written: {args.out}")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from aerolearn.replay import config_from_args, replay, write_replay_report

    cfg = config_from_args(args.estimator, args.config)
    result = replay(args.log, cfg, vehicle=args.vehicle)
    out = Path(args.out) if args.out else Path("runs") / f"replay-{Path(args.log).stem}"
    report = write_replay_report(result, out, args.log, cfg)
    m = result.metrics
    px4 = m["px4_hover_thrust"]
    print(f"report: {report.resolve()}")
    print(
        f"hover thrust: {m['hover_thrust']:.4f} ({m['estimator']})"
        + (
            f", PX4's estimate {px4:.4f} ({100 * m['relative_difference']:+.2f} %)"
            if px4 is not None
            else ""
        )
    )
    return 0


def _cmd_learn_gp(args: argparse.Namespace) -> int:
    from aerolearn.config import from_mapping, load_toml
    from aerolearn.io import load_flight_log
    from aerolearn.io.learning import ThrustModel
    from aerolearn.learning.from_log import AXES, learn_gp_prior
    from aerolearn.learning.gp import MixtureConfig

    log = load_flight_log(args.log, rate_hz=args.rate)
    if args.mass:
        mass = float(args.mass)
    else:
        from aerolearn.models import resolve_vehicle

        name = args.vehicle or log.meta.get("vehicle")
        try:
            mass = resolve_vehicle(str(name)).mass
        except AerolearnError:
            raise ConfigError(
                f"learn-gp: the nominal model needs the vehicle's mass: give --vehicle or --mass "
                f"(the log's vehicle {name!r} is not a known vehicle)"
            ) from None
    mix = from_mapping(MixtureConfig, load_toml(args.config), args.config) if args.config else None
    thrust = ThrustModel(mass_kg=mass, hover_thrust=args.hover_thrust or 0.0)
    prior = learn_gp_prior(log, mass, args.rate, mix, thrust, source=str(args.log))
    out = Path(args.out) if args.out else Path(f"gp-prior-{Path(args.log).stem}.npz")
    prior.save(out)
    m = prior.metrics
    print(
        f"GP prior from {args.log}: {m['samples']:.0f} samples at {args.rate:g} Hz, mass {mass} kg"
    )
    print("axis  mean target [N]  GP mean [N]  signal var  noise var  lengthscales min..max")
    for ax, h in zip(AXES, prior.hypers, strict=True):
        print(
            f"{ax:4s}  {m[f'force_mean_{ax}_N']:+15.4f}  {m[f'gp_force_mean_{ax}_N']:+11.4f}  "
            f"{h.signal_var:10.3g}  {h.noise_var:9.3g}  "
            f"{min(h.lengthscales):.3g}..{max(h.lengthscales):.3g}"
        )
    print(f"written: {out} (use it as gp.prior / GpNmpcConfig.prior)")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from aerolearn.compare import compare

    table, figure = compare(args.dirs, out=args.out or "runs/compare")
    print(table, end="")
    if figure is not None:
        print(f"figure: {figure.resolve()}")
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from aerolearn.config import from_mapping, load_toml
    from aerolearn.tuning.exploration import SearchSpace
    from aerolearn.tuning.grading import FlightCharacter
    from aerolearn.tuning.tune import tune

    space = from_mapping(SearchSpace, load_toml(args.space), args.space) if args.space else None
    paths = tune(
        args.vehicle,
        args.out,
        FlightCharacter(args.character),
        episodes=args.episodes,
        sessions=args.sessions,
        model=args.model,
        data=args.data,
        logs=args.log,
        seed=args.seed,
        workers=args.workers,
        address=args.address,
        quick=args.quick,
        progress=not args.no_progress,
        space=space,
    )
    if not paths:
        print("no positively graded weight set found; try more --episodes or --sessions")
        return 1
    for p in paths:
        print(f"written: {p}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``aerolearn``."""
    from aerolearn import __version__

    p = argparse.ArgumentParser(prog="aerolearn", description=__doc__)
    p.add_argument("--version", action="version", version=f"aerolearn {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the registered experiments").set_defaults(fn=_cmd_list)
    s = sub.add_parser(
        "show",
        help="print an experiment's default configuration as TOML ('show profile': the values "
        "of the flight plant profile with their sources; 'show labels': the run labels' "
        "declared computation latencies and their sources)",
    )
    s.add_argument("name", help="experiment name, 'profile' or 'labels'")
    s.set_defaults(fn=_cmd_show)
    r = sub.add_parser("run", help="run an experiment and write its report")
    r.add_argument("name", nargs="?", help="experiment name (omit with --scenario)")
    r.add_argument(
        "--scenario",
        help="fly a scenario TOML file (or a shipped scenario name) with --controllers",
    )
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
    r.add_argument(
        "--profile",
        choices=("flight", "ideal"),
        help="the simulated world of every flight (default: the configuration's, 'flight'; "
        "'aerolearn show profile' lists its values)",
    )
    r.add_argument(
        "--beside",
        choices=("flight", "ideal"),
        help="also fly the experiment on this plant profile (same seed and settings) and show "
        "its numbers beside this run's in the report's thesis table (thesis | ours | ours on "
        "PROFILE); its own report goes to OUT/beside-PROFILE",
    )
    r.add_argument("--no-progress", action="store_true", help="hide progress bars")
    r.add_argument(
        "--resume", action="store_true", help="resume an interrupted study from DIR/checkpoints"
    )
    r.add_argument(
        "--realtime",
        action="store_true",
        help="time every controller step by its measured wall time on this machine (default: "
        "each label's declared latency, 'aerolearn show labels')",
    )
    r.add_argument(
        "--allow-failures",
        action="store_true",
        help="exit 0 even when runs did not end ok (default: exit status 3)",
    )
    r.set_defaults(fn=_cmd_run)
    d = sub.add_parser("demo", help="run the main experiment and print where the report is")
    d.add_argument("--out")
    d.add_argument("--quick", action="store_true")
    d.set_defaults(fn=_cmd_demo)
    b = sub.add_parser("bench", help="benchmarks that report numbers")
    b.add_argument("what", choices=("sim", "ocp", "flc", "gp", "build", "long"))
    b.add_argument("--quick", action="store_true")
    b.add_argument(
        "--steps", type=int, default=100_000, help="long: controller steps (default 100000)"
    )
    b.add_argument(
        "--no-trace", action="store_true", help="long: without tracemalloc (timings undisturbed)"
    )
    b.add_argument("--out", help="write the result as JSON")
    b.set_defaults(fn=_cmd_bench)
    rp = sub.add_parser("replay", help="run an estimator over a recorded flight log")
    rp.add_argument("log", help="flight log: PX4 .ulg, or .csv/.parquet in aerolearn's layout")
    rp.add_argument("--estimator", help="nmhe (default) or ls")
    rp.add_argument("--vehicle", help="vehicle TOML file or shipped name (adds max thrust in N)")
    rp.add_argument("--config", help="TOML file of replay settings (ReplayConfig)")
    rp.add_argument("--out", help="output directory (default runs/replay-<log name>)")
    rp.set_defaults(fn=_cmd_replay)
    lg = sub.add_parser("learn-gp", help="learn a GP-NMPC prior (data, hyperparameters) from a log")
    lg.add_argument("log", help="flight log: .ulg, .csv/.parquet (docs/logs.md) or aerolearn .npz")
    lg.add_argument("--vehicle", help="vehicle TOML file or shipped name (its mass)")
    lg.add_argument(
        "--mass", type=float, help="mass of the nominal model, kg (instead of --vehicle)"
    )
    lg.add_argument(
        "--hover-thrust", type=float, help="normalized hover thrust (default: the log's)"
    )
    lg.add_argument(
        "--rate", type=float, default=50.0, help="GP-NMPC control rate, Hz (default 50)"
    )
    lg.add_argument(
        "--config", help="TOML of the mixture settings (MixtureConfig: lags, long_s, ...)"
    )
    lg.add_argument("--out", help="prior file (default gp-prior-<log name>.npz)")
    lg.set_defaults(fn=_cmd_learn_gp)
    c = sub.add_parser("compare", help="metrics of finished runs side by side")
    c.add_argument("dirs", nargs="+", help="run directories holding metrics.json")
    c.add_argument("--out", help="directory for compare.md and compare.png (default runs/compare)")
    c.set_defaults(fn=_cmd_compare)
    t = sub.add_parser("tune", help="tune the ch. 6 NMPC's weights for a vehicle (writes TOML)")
    t.add_argument("vehicle", help="vehicle name or TOML file")
    t.add_argument("--out", default="nmpc-tuned.toml", help="TOML of the best set")
    t.add_argument("--character", choices=("neutral", "agile", "smooth"), default="neutral")
    t.add_argument("--episodes", type=int, default=500)
    t.add_argument("--sessions", type=int, default=1)
    t.add_argument("--model", help="DNN checkpoint (default: train one)")
    t.add_argument(
        "--data", help="table (CSV/Parquet, docs/tuning.md layout) to train the DNN from"
    )
    t.add_argument(
        "--log",
        action="append",
        help="flight log to train the DNN from (.ulg, or .csv/.parquet of docs/logs.md); repeatable",
    )
    t.add_argument(
        "--space",
        help="TOML of the search space (6.4): int_low, int_high, scales (10); default quad-micro's",
    )
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--workers", type=int, default=1)
    t.add_argument("--address")
    t.add_argument("--quick", action="store_true")
    t.add_argument("--no-progress", action="store_true")
    t.set_defaults(fn=_cmd_tune)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``aerolearn`` command."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.fn(args) or 0)
    except OutputError as exc:
        print(f"aerolearn: error: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    except AerolearnError as exc:
        print(f"aerolearn: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        print(f"aerolearn: error: {exc.strerror} ({exc.filename or 'output'})", file=sys.stderr)
        return EXIT_OUTPUT


def _one_line(exc: BaseException) -> str:
    """An error message on one line (a compiler's quoted output may span several)."""
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())
