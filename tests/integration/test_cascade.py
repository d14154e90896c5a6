"""``nmhe/cascade-square`` in quick mode on the default ``flight`` world: runs, bounded commands,
learning helps (§3.4.2), and flies only with the loop's delays declared (issue 23)."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from dataclasses import replace

import numpy as np
import pytest

import aerolearn.experiments.nmhe.cascade_square as cascade
from aerolearn.config import from_mapping
from aerolearn.errors import ConfigError
from aerolearn.experiments import catalog
from aerolearn.experiments.base import RunContext
from aerolearn.ocp import Backend
from aerolearn.recipes import build_cascade, declared_delays
from aerolearn.sim.profile import PlantProfile
from aerolearn.sim.runner import simulate
from aerolearn.sim.settings import RunnerConfig


@pytest.fixture(scope="module")
def result():
    # in-process: casadi-rti (acados must not be loaded beside casadi's hpipm; the default acados
    # run is exercised in a subprocess below)
    exp = catalog.get("nmhe/cascade-square")
    cfg = replace(exp.quick_config(exp.default_config()), backend=Backend.CASADI_RTI)
    assert cfg.profile is PlantProfile.FLIGHT
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return exp.run(cfg, RunContext(seed=0, progress=False))


def test_quick_runs_ok_within_bounds(result):
    assert set(result.runs) == {"cascade", "cascade-nmhe"}
    for label, run in result.runs.items():
        assert run["exit_status"] == "ok", label
        assert run["constraint_violations"] == {"count": 0, "worst": 0.0, "nonfinite": 0}
        assert run["fallback_steps"] <= 5
    assert "coefficients" in result.figures
    assert any("cascade-nmhe: mean Euclidean" in r.quantity for r in result.thesis)


def test_the_report_says_the_labels_were_told_the_worlds_delays(result):
    # the flight profile's motion-capture latency, actuator delay and motor lag (sim.profile)
    told = [n for n in result.notes if "told this world's own loop delays" in n]
    assert len(told) == 1
    assert "estimate latency 20 ms, actuator delay 20 ms, motor lag 40 ms" in told[0]


def test_learning_helps(result):
    nominal, learned = result.runs["cascade"], result.runs["cascade-nmhe"]
    assert learned["euclidean_error_mean_m"] < nominal["euclidean_error_mean_m"]
    for name in ("KF", "Ktau"):
        err = learned["coefficient_rel_error_mean"][name]
        assert err < 0.05 < 0.19 < nominal["coefficient_rel_error_mean"][name]


def test_without_the_declared_delays_the_flight_world_crashes_it():
    # the mechanism: the L-NMPC closes the attitude loop on rotor speeds through 20 ms of
    # estimate latency, 20 ms of actuator delay and a 40 ms motor lag; not told of them, the
    # cascade crashes within about a second (with them, the fixture's flight is ok)
    cfg = replace(
        cascade.CascadeSquareConfig(controllers=("cascade",)),
        backend=Backend.CASADI_RTI,
        laps=1,
        speed=1.0,
        t_start=1.5,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vehicle = cascade.flown_vehicle(cfg)
        scen = cascade.cascade_scenario(cfg)
        world = scen.flight.resolve_world(vehicle)
        assert declared_delays(world).any
        built = build_cascade("cascade", vehicle, cfg.backend)  # no delays declared
        log = simulate(
            vehicle,
            built.controller,
            scen.reference,
            3.0,
            x0=np.zeros(12),
            disturbances=(*scen.disturbances, *world.disturbances),
            config=RunnerConfig(sensors=world.sensors),
            seed=0,
            initial_command=[0.0] * 4,
            compute_latency_s=built.compute_latency_s,
        )
    assert log.meta["exit_status"] == "crash"
    assert log.t[-1] < 2.0


def test_config_is_toml_loadable():
    cfg = from_mapping(cascade.CascadeSquareConfig, {"laps": 1, "controllers": ["cascade"]})
    assert cfg.controllers == ("cascade",)
    with pytest.raises(ConfigError):
        from_mapping(cascade.CascadeSquareConfig, {"controllers": ["pid"]})
    with pytest.raises(ConfigError):
        from_mapping(cascade.CascadeSquareConfig, {"lapz": 1})


@pytest.mark.acados
def test_default_acados_run_in_a_fresh_process(tmp_path):
    # `aerolearn run nmhe/cascade-square --quick` as a user runs it: acados and the flight world
    # by default
    cmd = [sys.executable, "-m", "aerolearn.cli", "run", "nmhe/cascade-square", "--quick"]
    proc = subprocess.run(
        [*cmd, "--out", str(tmp_path), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["config"]["backend"] == "acados"
    learned = doc["runs"]["cascade-nmhe"]
    if any("acados unavailable" in n for n in doc["notes"]):
        pytest.skip("acados unavailable on this machine")
    assert learned["exit_status"] == "ok" and learned["nmhe_failures"] == 0
    assert learned["euclidean_error_mean_m"] < doc["runs"]["cascade"]["euclidean_error_mean_m"]
    for name in ("KF", "Ktau"):
        assert learned["coefficient_rel_error"][name]["any"]["mean"] < 0.05


def test_the_rotor_limit_note_follows_the_drift_amplitude():
    assert cascade.omega_max_note(1300.0, 0.2).endswith("at K_F - 20 %).")
    other = cascade.omega_max_note(1300.0, 0.3)
    assert "this run's drift is +-30 %" in other and "does not hold" in other
