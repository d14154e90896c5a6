"""The small things a newcomer meets first: show, error messages, progress lines, the PID example."""

import io
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from aerolearn.cli import main
from aerolearn.config import to_mapping
from aerolearn.config_doc import STATE_LABELS, dumps_commented, field_docs
from aerolearn.experiments.catalog import get, names
from aerolearn.progress import PlainProgress, progress_bar


def test_show_comments_every_documented_field_and_parses_back(capsys):
    assert main(["show", "pid/circle"]) == 0
    text = capsys.readouterr().out
    cfg = get("pid/circle").default_config()
    assert tomllib.loads(text) == to_mapping(cfg)
    lines = text.splitlines()
    # each field's line is preceded by its meaning (with unit) from the Attributes docstring
    i = lines.index("speed = 1.0")
    assert lines[i - 1] == "# circle, m/s"
    # an unset field says what unset means (the flight profile's sensing setup decides)
    i = next(k for k, ln in enumerate(lines) if ln.startswith("# sensor_delay_s: "))
    assert "measurement latency, s" in lines[i] and lines[i].endswith("(not set)")
    assert 'profile = "flight"' in lines
    # the 12 numbers of noise_std, each labelled with its state and unit (where it is set)
    cfg = replace(cfg, flight=replace(cfg.flight, noise_std=(0.01,) * 12))
    lines = dumps_commented(cfg).splitlines()
    start = lines.index("noise_std = [")
    body = lines[start + 1 : start + 13]
    assert [ln.split("# ")[1] for ln in body] == list(STATE_LABELS)
    assert lines[start + 13] == "]"


def test_show_of_every_experiment_parses_back():
    for n in names():
        cfg = get(n).default_config()
        assert tomllib.loads(dumps_commented(cfg)) == to_mapping(cfg), n


def test_field_docs_reads_grouped_and_semicolon_entries():
    from aerolearn.estimation.nmhe import NmheConfig

    d = field_docs(NmheConfig)
    assert d["M"].startswith("window length")
    assert d["rate_hz"].startswith("estimator rate, Hz")
    assert "0.0316" in d["P_arrival_x"]  # a continuation line is kept


def test_error_messages_carry_no_stray_quotes(capsys):
    assert main(["show", "no/such"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("aerolearn: error: no experiment 'no/such'; available: ")


def test_plain_progress_prints_periodic_lines_without_carriage_returns():
    now = [0.0]
    out = io.StringIO()
    bar = PlainProgress(60, desc="pid", unit="s", stream=out, interval_s=10.0, clock=lambda: now[0])
    for _ in range(60):
        now[0] += 1.0  # one second of wall time per step
        bar.update(1)
    bar.close()
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert lines[0] == "pid: 10/60 s (17 %)"
    assert lines[-1] == "pid: 60/60 s (100 %)"
    assert len(lines) == 6  # every 10 s, the last line not repeated by close()


def test_progress_bar_is_plain_off_a_terminal_and_silent_when_disabled(monkeypatch):
    monkeypatch.delenv("AEROLEARN_PROGRESS", raising=False)
    out = io.StringIO()
    assert isinstance(progress_bar(5, stream=out), PlainProgress)
    with progress_bar(5, desc="x", disable=True, stream=out) as bar:
        bar.update(5)
    assert out.getvalue() == ""
    monkeypatch.setenv("AEROLEARN_PROGRESS", "bar")
    assert not isinstance(progress_bar(5, stream=out, disable=True), PlainProgress)


def test_a_flights_progress_ends_on_a_whole_line_at_its_end(monkeypatch, capsys):
    from aerolearn.control.pid import PidController
    from aerolearn.models import load_vehicle
    from aerolearn.references import Hover
    from aerolearn.sim.runner import simulate

    monkeypatch.setenv("AEROLEARN_PROGRESS", "plain")
    v = load_vehicle("quad-micro")
    simulate(v, PidController(vehicle=v), Hover((0.0, 0.0, 1.0), 2.6), 2.6, progress=True)
    err = capsys.readouterr().err
    assert err.endswith("\n") and "\r" not in err
    assert err.splitlines()[-1] == "pid: 3/3 s (100 %)"  # not the last whole second it passed


def test_pid_controller_takes_the_vehicle_mass_and_warns_without():
    from aerolearn.control.pid import PidConfig, PidController
    from aerolearn.models import load_vehicle
    from aerolearn.models.params import GRAVITY

    quad = load_vehicle("quad-m100")
    c = PidController(vehicle=quad)
    assert c.cfg.mass == quad.mass
    assert c.command_bounds[1][3] == pytest.approx(PidConfig().thrust_max_g * quad.mass * GRAVITY)
    with pytest.warns(UserWarning, match="no vehicle given; assuming mass 1.442 kg"):
        PidController()


def test_simulate_takes_the_controllers_bounds():
    from aerolearn.control.pid import PidController
    from aerolearn.experiments import metrics
    from aerolearn.models import load_vehicle
    from aerolearn.references import Circle
    from aerolearn.sim.runner import simulate

    vehicle = load_vehicle("tricopter-3dp")
    ref = Circle(radius=1.5, speed=1.0, z=1.5, laps=1)
    ctrl = PidController(vehicle=vehicle)
    log = simulate(vehicle, ctrl, ref, 2.0, seed=0)
    lo, hi = ctrl.command_bounds
    assert log.meta["command_lower"] == pytest.approx(lo)
    assert log.meta["command_upper"] == pytest.approx(hi)
    assert np.all(np.isfinite(log.meta["command_upper"]))
    cv = metrics.constraint_violations(log)
    assert cv["nonfinite"] == 0 and cv["count"] == 0  # the PID clips to its bounds
