"""Record or compare run logs bit for bit, to check that a structural change changed no result.

Usage::

    python tools/log_regression.py record DIR   # fly the cases, save their logs under DIR
    python tools/log_regression.py compare DIR  # fly them again and compare with DIR exactly

The cases: ``pid/circle --quick`` and ``nmhe/payload-drop --quick`` (NMPC and NMPC-NMHE) through the
CLI, plus direct :func:`~aerolearn.sim.runner.simulate` flights with a command delay, a delayed and
dropping sensor, a gust, actuator commands on a quadrotor and an early crash. Columns that hold
wall-clock timings are not compared (they differ from run to run by nature).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np


def _timing_keys(log) -> tuple[str, ...]:
    """Columns and meta keys that hold wall-clock timings (``*time*_ms``, ``wall_time_s``)."""
    keys = [*log.ctrl, *log.est, *log.meta]
    return tuple(k for k in keys if "time" in k and (k.endswith("_ms") or k == "wall_time_s"))


CLI_CASES = {
    "pid": "pid/circle",
    "nmhe": "nmhe/payload-drop",
    "cascade": "nmhe/cascade-square",
    "slflc": "slflc/wind-hover",
}


def _direct_logs():
    from aerolearn.control.pid import PidConfig, PidController
    from aerolearn.interfaces import CommandKind, ControlOutput
    from aerolearn.models import hover_trim, load_vehicle
    from aerolearn.references import Hover
    from aerolearn.sim.disturbances import CommandDelay, FanGust, MotorLag
    from aerolearn.sim.runner import RunnerConfig, simulate
    from aerolearn.sim.sensors import DropoutMode, SensorConfig

    class Const:
        name, rate_hz = "const", 50.0

        def __init__(self, cmd, kind=CommandKind.ATTITUDE_THRUST):
            self.cmd, self.kind = np.asarray(cmd, float), kind

        def reset(self):
            pass

        def step(self, t, m, r, e):
            return ControlOutput(self.cmd.copy(), self.kind, {"nan": float(np.isnan(m).any())})

    tri, quad = load_vehicle("tricopter-3dp"), load_vehicle("quad-micro")
    ref = Hover(point=(0, 0, 1.0), duration=3.0)
    sens = SensorConfig(
        noise_std=(0.01,) * 12, delay_s=0.02, dropout=0.2, dropout_mode=DropoutMode.NAN
    )
    cfg = RunnerConfig(sensors=sens, fly_away_m=100.0)
    x0 = hover_trim(tri).state((0.0, 0.0, 1.0))
    out = {
        "pid_delay": simulate(
            tri,
            PidController(PidConfig(mass=tri.mass)),
            ref,
            3.0,
            x0=x0,
            seed=3,
            config=cfg,
            disturbances=(CommandDelay(0.03), FanGust(), MotorLag(0.02)),
        ),
        "quad_act": simulate(
            quad,
            Const(hover_trim(quad).actuators, CommandKind.ACTUATORS),
            ref,
            1.0,
            x0=hover_trim(quad).state((0.0, 0.0, 1.0)),
            seed=1,
        ),
        "crash": simulate(tri, Const([0, 0, 0, 0.0]), ref, 3.0, x0=x0, seed=2),
    }
    return out


def _fly(dest: Path) -> dict[str, Path]:
    paths: dict[str, Path] = {}
    for key, name in CLI_CASES.items():
        d = dest / key
        subprocess.run(
            [
                sys.executable,
                "-m",
                "aerolearn.cli",
                "run",
                name,
                "--quick",
                "--no-progress",
                "--out",
                str(d),
            ],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        for p in sorted((d / "logs").glob("*.npz")):
            paths[f"{key}/{p.stem}"] = p
    for key, log in _direct_logs().items():
        paths[f"direct/{key}"] = log.save(dest / "direct" / f"{key}.npz")
    return paths


def main(argv: list[str]) -> int:
    from aerolearn.log import Log

    mode, base = argv[0], Path(argv[1])
    if mode == "record":
        for k, p in _fly(base).items():
            print("recorded", k, p)
        return 0
    new = _fly(base.with_name(base.name + "-new"))
    bad = 0
    for k, p in new.items():
        old = (
            base / (k + ".npz")
            if k.startswith("direct/")
            else base / k.split("/")[0] / "logs" / (k.split("/")[1] + ".npz")
        )
        a, b = Log.load(p), Log.load(old)
        same = a.equals(b, ignore=_timing_keys(a) + _timing_keys(b))
        print("identical" if same else "DIFFERENT", k)
        bad += not same
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
