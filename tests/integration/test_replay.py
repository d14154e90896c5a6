"""Estimator replay of the PX4 SITL take-off log, and `aerolearn compare`."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from aerolearn.cli import main
from aerolearn.errors import LogFormatError
from aerolearn.io.spans import airborne_span
from aerolearn.replay import ReplayConfig, ReplayEstimator, replay

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("AEROLEARN_SHARED_DATA", REPO.parent / "shared" / "data"))
ULG = DATA / "px4-sitl-takeoff.ulg"
needs_log = pytest.mark.skipif(
    not ULG.is_file(), reason=f"the PX4 sample log is not at {ULG} (../shared/data of the repo)"
)


@needs_log
def test_replay_nmhe_recovers_px4_hover_thrust(tmp_path):
    out = tmp_path / "rep"
    assert main(["replay", str(ULG), "--estimator", "nmhe", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    h, px4 = doc["hover_thrust"], doc["px4_hover_thrust"]
    assert 0.47 < px4 < 0.51  # PX4 logged about 0.49
    assert abs(h - px4) / px4 < 0.01
    run = doc["runs"]["replay-nmhe"]
    # the airborne part: take-off at ~19 s, descent below 0.15 m before ~26 s
    assert 18.8 < run["airborne_from_s"] < 19.8 and 25.0 < run["airborne_to_s"] < 27.0
    assert run["solver_failures"] == 0
    # the independent least-squares fit of the accelerometer agrees
    assert abs(run["hover_thrust_ls"] - px4) / px4 < 0.05
    for f in ("report.md", "estimates.png", "innovations.png", "flight.png", "commands.png"):
        assert (out / f).is_file()
    from aerolearn.log import Log

    lg = Log.load(out / "logs" / "replay-nmhe.npz")
    assert lg.meta["estimate_names"][0] == "hover_thrust"
    assert np.all(np.isfinite(lg.estimate))


@needs_log
def test_replay_ls_and_vehicle(tmp_path):
    res = replay(ULG, ReplayConfig(estimator=ReplayEstimator.LS), vehicle="quad-m100")
    m = res.metrics
    assert abs(m["hover_thrust"] - m["px4_hover_thrust"]) / m["px4_hover_thrust"] < 0.05
    # with the vehicle's mass the full-command thrust follows: m g / T_h
    from aerolearn.models import load_vehicle
    from aerolearn.models.params import GRAVITY

    assert m["max_thrust_N"] == pytest.approx(
        load_vehicle("quad-m100").mass * GRAVITY / m["hover_thrust"], rel=1e-9
    )


def test_replay_of_a_grounded_log_is_a_clear_error(tmp_path):
    n = 200
    t = np.arange(n) * 0.02
    cols = {"t": t}
    for c in ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"):
        cols[c] = np.zeros(n)
    cols.update(thrust=np.zeros(n), cmd_phi=np.zeros(n), cmd_theta=np.zeros(n))
    cols.update(cmd_psi=np.zeros(n), cmd_thrust=np.zeros(n))
    p = tmp_path / "ground.csv"
    p.write_text(
        ",".join(cols)
        + "\n"
        + "\n".join(
            ",".join(repr(float(v)) for v in row) for row in np.column_stack(list(cols.values()))
        )
        + "\n"
    )
    with pytest.raises(LogFormatError, match=r"no airborne segment: airborne 0\.0 s of 4\.0 s"):
        replay(p)
    assert main(["replay", str(p), "--out", str(tmp_path / "o")]) == 2


HARDWARE = DATA / "px4-hardware-ground.ulg"


@pytest.mark.skipif(not HARDWARE.is_file(), reason=f"the PX4 hardware log is not at {HARDWARE}")
def test_replay_of_an_old_log_that_never_arms_is_one_line(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["replay", str(HARDWARE), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1  # one line: the loader's warnings are not printed before it
    assert "no airborne segment: never armed" in err and "airborne 0.0 s" in err
    assert "the height rises at most 0.0" in err  # what was found instead
    assert not out.exists()  # nothing written for a log that cannot be replayed


def test_airborne_span_takes_the_longest_run():
    from aerolearn.io.timebase import assemble_log

    n = 100
    z = np.zeros(n)
    z[10:20] = 1.0
    z[40:80] = 2.0
    zeros = np.zeros((n, 3))
    log = assemble_log(
        np.arange(n) * 0.1 + 5.0,
        np.column_stack([zeros[:, :2], z]),
        zeros,
        zeros,
        zeros,
        np.zeros((n, 4)),
        np.zeros((n, 0)),
        {"thrust": np.zeros(n)},
        {},
    )
    assert airborne_span(log, 0.15) == (40, 80)


def test_compare_puts_runs_side_by_side(tmp_path, capsys):
    for name, e in (("a", 0.1), ("b", 0.2)):
        d = tmp_path / name
        d.mkdir()
        doc = {
            "config": {"radius": 1.5, "flight": {"vehicle": "tricopter-3dp", "dropout": e}},
            "runs": {"pid": {"euclidean_error_mean_m": e, "exit_status": "ok"}},
        }
        (d / "metrics.json").write_text(json.dumps(doc))
    rep = tmp_path / "c"
    rep.mkdir()
    agg = {"n_repeats": 3, "metrics": {"euclidean_error_mean_m": {"mean": 0.3, "std": 0.05}}}
    (rep / "metrics.json").write_text(json.dumps({"runs": {"pid": agg}}))
    out = tmp_path / "cmp"
    dirs = [str(tmp_path / n) for n in ("a", "b", "c")]
    assert main(["compare", *dirs, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    row = next(ln for ln in text.splitlines() if ln.startswith("| euclidean_error_mean_m"))
    assert row.split("|")[2:5] == [" 0.1 ", " 0.2 ", " 0.3 ± 0.05 "]
    assert "a/pid" in text and "c/pid" in text
    # what differs between the configurations: only flight.dropout (c has no config: None)
    diff = text.split("Configuration differences:")[1]
    assert "| flight.dropout | 0.1 | 0.2 | – |" in diff
    assert "radius" in diff and "| radius | 1.5 | 1.5 | – |" in diff
    assert (out / "compare.png").is_file() and (out / "compare.md").is_file()
    assert main(["compare", str(tmp_path / "missing")]) == 2


@needs_log
def test_replay_of_the_same_flight_as_a_table_agrees(tmp_path):
    from aerolearn.io import load_flight_log
    from aerolearn.io.tabular import write_table

    csv = write_table(load_flight_log(ULG, rate_hz=50.0), tmp_path / "flight.csv")
    cfg = ReplayConfig(estimator=ReplayEstimator.LS)
    a, b = replay(ULG, cfg).metrics, replay(csv, cfg).metrics
    # the table is resampled from 50 Hz rows to the 30 Hz time base: the same fit within 0.5 %
    assert b["hover_thrust"] == pytest.approx(a["hover_thrust"], rel=5e-3)
    assert b["px4_hover_thrust"] is None  # the table has no hover_thrust_ref column
