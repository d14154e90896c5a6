"""Plots: figures with the expected axes, labels, and PNG files."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from matplotlib.figure import Figure

from aerolearn.errors import ConfigError
from aerolearn.experiments import plots
from aerolearn.log import TRUTH_NAMES, Log
from aerolearn.references import Circle

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def circle_log(offset: float, with_solver: bool = True, with_estimates: bool = True) -> Log:
    ref = Circle(radius=1.5, speed=1.0)
    t = np.arange(0.0, 6.0, 0.02)
    s = ref.evaluate(t)
    n = len(t)
    state = np.zeros((n, 12))
    state[:, :3] = s.pos + offset
    cmd = np.column_stack([0.1 * np.sin(t), 0.1 * np.cos(t), np.zeros(n), np.full(n, 14.0)])
    truth = np.tile([1.5, 0.5, 0.0, 0.0, 1.0, 1.0], (n, 1))
    est = (
        np.column_stack([1.5 + 0.1 * np.exp(-t), np.minimum(t, 4.0)])
        if with_estimates
        else np.zeros((n, 0))
    )
    ctrl = {"kkt": 1e-3 * np.exp(-t), "solve_time_ms": np.full(n, 1.2), "status": np.zeros(n)}
    return Log(
        t=t,
        state=state,
        meas=state.copy(),
        ref_pos=s.pos,
        ref_vel=s.vel,
        ref_yaw=s.yaw,
        command=cmd,
        actuators=np.zeros((n, 4)),
        truth=truth,
        estimate=est,
        ctrl=ctrl if with_solver else {},
        meta={
            "truth_names": list(TRUTH_NAMES),
            "estimate_names": ["m", "Fx"] if with_estimates else [],
            "estimate_bounds": {"m": [0.5, 3.0], "Fx": [-4.0, 4.0]},
            "command_kind": "attitude-thrust",
            "command_lower": [-0.5, -0.5, -3.14, 0.0],
            "command_upper": [0.5, 0.5, 3.14, 30.0],
            "exit_status": "completed",
        },
    )


@pytest.fixture
def logs() -> dict[str, Log]:
    return {"nmpc": circle_log(0.1), "nmpc-nmhe": circle_log(0.02)}


def _labels(fig: Figure) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes]


@pytest.mark.parametrize(
    ("fn", "n_axes"),
    [
        (plots.trajectory, 2),
        (plots.errors, 2),
        (plots.commands, 4),
        (plots.estimates, 2),
        (plots.solver_stats, 2),
    ],
)
def test_figures_have_expected_axes_and_save(fn, n_axes, logs, tmp_path) -> None:
    fig = fn(logs)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == n_axes
    assert all(lbl for lbl in _labels(fig)), _labels(fig)
    for ax in fig.axes:
        handles, _ = ax.get_legend_handles_labels()
        assert handles  # every axis has a legend entry (or a "not logged" note)
    out = plots.save(fig, tmp_path / "sub" / fn.__name__)
    assert out.suffix == ".png" and out.read_bytes()[:8] == PNG_MAGIC
    assert (
        "matplotlib.pyplot" not in sys.modules or not sys.modules["matplotlib.pyplot"].get_fignums()
    )


def test_contents(logs) -> None:
    fig = plots.trajectory(logs)
    xy = fig.axes[0]
    assert [line.get_label() for line in xy.get_lines()] == ["reference", "nmpc", "nmpc-nmhe"]
    assert xy.get_xlabel() == "x [m]" and fig.axes[1].get_xlabel() == "t [s]"
    cmd = plots.commands(logs)
    assert "[N]" in cmd.axes[3].get_ylabel()
    bounds = [ln for ln in cmd.axes[3].get_lines() if ln.get_linestyle() == ":"]
    assert sorted(float(ln.get_ydata()[0]) for ln in bounds) == [0.0, 30.0]
    est = plots.estimates(logs)
    assert est.axes[0].get_ylabel() == "m [kg]" and est.axes[1].get_ylabel() == "Fx [N]"
    assert "truth" in [ln.get_label() for ln in est.axes[0].get_lines()]
    err = plots.errors(logs)
    assert "mean 0.173 m" in err.axes[0].get_lines()[0].get_label()  # sqrt(3) * 0.1


def test_commands_draw_each_runs_own_bounds() -> None:
    a, b = circle_log(0.1), circle_log(0.05)
    b.meta["command_upper"] = [0.35, 0.35, 3.14, 12.0]  # another vehicle's thrust bound
    fig = plots.commands({"pid": a, "sl-flc": b})

    def bounds(ax):
        lines = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
        return {(ln.get_color(), float(ln.get_ydata()[0])) for ln in lines}

    thrust = bounds(fig.axes[3])
    # each label's bounds in its colour: 0 and 30 N for pid (C0), 0 and 12 N for sl-flc (C1)
    cols = {c for c, _ in thrust}
    assert len(cols) == 2 and "k" not in cols
    by_colour = {c: sorted(v for cc, v in thrust if cc == c) for c in cols}
    assert sorted(by_colour.values()) == [[0.0, 12.0], [0.0, 30.0]]
    labels = [ln.get_label() for ln in fig.axes[3].get_lines()]
    assert "pid bounds" in labels and "sl-flc bounds" in labels
    # the yaw channel's bounds are shared: drawn once, in black
    yaw = bounds(fig.axes[2])
    assert yaw == {("k", -3.14), ("k", 3.14)}


def test_missing_data_is_handled(tmp_path) -> None:
    bare = {"flc": circle_log(0.05, with_solver=False, with_estimates=False)}
    assert len(plots.estimates(bare).axes) == 1
    fig = plots.solver_stats(bare)
    assert len(fig.axes) == 1
    assert plots.save(fig, tmp_path / "s.png").exists()


def test_solver_figure_leaves_out_a_kkt_panel_with_nothing_to_show() -> None:
    pid = circle_log(0.05, with_estimates=False)
    pid.ctrl.pop("kkt")
    pid.ctrl.pop("status")
    fig = plots.solver_stats({"pid": pid})
    assert _labels(fig) == ["solve time [ms]"]
    both = plots.solver_stats({"pid": pid, "nmpc": circle_log(0.1)})
    assert _labels(both) == ["KKT tolerance [-]", "solve time [ms]"]


def test_boxplot_groups(tmp_path) -> None:
    values = {
        "level 1": {"nmpc": [0.15, 0.16, 0.17], "nmpc-nmhe": [0.09, 0.1, 0.095]},
        "level 2": {"nmpc": [0.2, 0.22, 0.21], "nmpc-nmhe": [0.1, 0.12, 0.11]},
        "level 3": {"nmpc": [0.3, 0.28, 0.31]},
    }
    fig = plots.boxplot(values, ylabel="mean Euclidean error [m]")
    assert len(fig.axes) == 1
    ax = fig.axes[0]
    assert ax.get_ylabel() == "mean Euclidean error [m]"
    assert [tick.get_text() for tick in ax.get_xticklabels()] == ["level 1", "level 2", "level 3"]
    assert len(ax.patches) == 5  # one box per (level, label) with data
    assert ax.get_legend_handles_labels()[1] == ["nmpc", "nmpc-nmhe"]
    assert plots.save(fig, tmp_path / "box.png").read_bytes()[:8] == PNG_MAGIC


def test_bad_input(tmp_path, logs) -> None:
    with pytest.raises(ConfigError, match="logs"):
        plots.errors({})
    with pytest.raises(ConfigError, match="logs"):
        plots.errors({"a": 3})  # type: ignore[dict-item]
    with pytest.raises(ConfigError, match="values"):
        plots.boxplot({}, ylabel="x")
    with pytest.raises(ConfigError, match="path"):
        plots.save(plots.errors(logs), tmp_path / "x.pdf")
