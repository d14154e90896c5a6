"""faults/campaign: the quick campaign, a controller that raises, and a fault that must lose the vehicle."""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import replace

import pytest

import aerolearn.experiments.faults.flights as campaign_mod
import aerolearn.sim.faults as faults_mod
from aerolearn.experiments.base import RunContext
from aerolearn.experiments.faults.campaign import FaultCampaign
from aerolearn.experiments.faults.config import EXCEPTION, FaultCampaignConfig
from aerolearn.experiments.faults.flights import FaultJob, fly_faulted
from aerolearn.experiments.faults.tables import aggregate
from aerolearn.experiments.flight import fly_built
from aerolearn.experiments.run import run_experiment
from aerolearn.sim.faults import Fault, FaultKind
from aerolearn.sim.profile import PlantProfile

KEYS = (
    "survived",
    "runs",
    "max_excursion_m",
    "fallbacks_per_1000",
    "non_finite_commands",
    "exceptions",
)


def test_quick_campaign_reports_every_fault_and_label(tmp_path):
    report = run_experiment("faults/campaign", quick=True, out=tmp_path, progress=False)
    doc = json.loads((tmp_path / "metrics.json").read_text())
    cfg = FaultCampaign().quick_config(FaultCampaignConfig())
    assert len(cfg.kinds) >= 3 and "gp-nmpc" not in cfg.labels
    runs = doc["runs"]
    assert set(runs) == {f"{k}/{lab}" for k in cfg.kinds for lab in cfg.labels}
    for key, r in runs.items():
        assert all(k in r for k in KEYS), key
        assert r["non_finite_commands"] == 0 and r["exceptions"] == 0, key
    # a solver failure is flown where there is a solver, and drives it into its fallback
    sf = runs["solver-failure/nmpc-nmhe"]
    assert sf["runs"] == cfg.runs and sf["fallbacks_per_1000"] > 0
    assert runs["solver-failure/pid"]["runs"] == 0  # nothing to fail: not applicable
    # NaN measurements reach the controllers: they hold or fall back, and nothing is non-finite
    assert runs["nan-measurement/pid"]["fallbacks_per_1000"] > 0
    assert runs["none/pid"]["fallbacks_per_1000"] == 0
    assert doc["extra"]["totals"]["exceptions"] == 0
    assert (tmp_path / "survival.png").exists() and (tmp_path / "excursion.png").exists()
    per_run = json.loads((tmp_path / "fault_runs.json").read_text())
    assert len(per_run) == doc["extra"]["totals"]["runs"]
    assert "runs survived" in report.read_text() or "survived" in report.read_text()


def test_a_controller_that_raises_is_an_exit_status_never_an_exception(raiser_label):
    cfg = FaultCampaignConfig(
        labels=("test-raiser", "pid"), kinds=("none",), runs=1, flight_time=2.0, cascade_labels=()
    )
    res = FaultCampaign().run(cfg, RunContext(progress=False))
    r = res.runs["none/test-raiser"]
    assert r["exceptions"] == 1 and r["survived"] == 0 and r["runs"] == 1
    assert r["statuses"] == {EXCEPTION: 1}
    assert "RuntimeError: planted failure" in r["exception_messages"][0]
    assert res.runs["none/pid"]["survived"] == 1  # the campaign went on


def test_thrust_saturated_at_zero_loses_the_vehicle():
    job = FaultJob(
        "pid",
        Fault(FaultKind.ACTUATOR_SATURATION, onset_s=1.0, magnitude=0.0),
        seed=1,
        scenario="circle",
        flight_time=4.0,
    )
    r = fly_faulted(job)
    assert r["status"] in ("crash", "fly-away", "diverged") and r["exception"] is None
    assert r["exit_time_s"] < 4.0 or r["status"] == "diverged"
    a = aggregate([r])
    assert a["survived"] == 0 and a["runs"] == 1
    # the capped thrust (0 N, below the PID's lower bound) shows as a command at its bound
    assert r["command_at_bound_fraction"]["F_z"] > 0.5
    assert a["lost_command_at_bound_fraction"]["F_z"] > 0.5
    assert r["non_finite_commands"] == 0 and math.isfinite(r["excursion_m"])


def test_the_cascade_flies_an_inertia_mismatch(monkeypatch):
    injected, flown = [], []

    def inject_spy(fault, vehicle, *args, **kw):  # the model and the faulted pieces
        ff = faults_mod.inject(fault, vehicle, *args, **kw)
        injected.append((vehicle, ff))
        return ff

    def fly_spy(built, plant, *args, **kw):  # the plant the flight flies
        flown.append(plant)
        return fly_built(built, plant, *args, **kw)

    monkeypatch.setattr(campaign_mod, "inject", inject_spy)
    monkeypatch.setattr(campaign_mod, "fly_built", fly_spy)
    cfg = FaultCampaignConfig(
        labels=("pid",),
        kinds=(),
        cascade_labels=("cascade",),
        cascade_kinds=("inertia-mismatch",),
        runs=1,
        profile=PlantProfile.IDEAL,  # on flight the cascade crashes without a fault (world.md)
    )
    (job,) = FaultCampaign().jobs(cfg, RunContext())
    assert job.label == "cascade" and job.fault.kind is FaultKind.INERTIA_MISMATCH
    r = fly_faulted(job)
    assert r["status"] != EXCEPTION, r.get("exception")
    assert r["non_finite_commands"] == 0 and r["steps"] > 1000
    # the plant flew the mismatched inertia (1 + 0.2 times the model's, every component)
    ((model, ff),) = injected
    assert flown == [ff.plant]
    k = 1.0 + job.fault.sign * job.fault.magnitude
    assert job.fault.magnitude == 0.2 and k != 1.0
    for name in ("Ixx", "Iyy", "Izz", "Ixz"):
        assert getattr(ff.plant, name) == pytest.approx(k * getattr(model, name)), name
    assert ff.plant.mass == model.mass
    # and the cascade survives it: the whole square flown, within 1 m of the path, no fallback
    assert r["status"] == "ok" and r["exit_time_s"] == pytest.approx(job.flight_time)
    assert r["excursion_m"] < 1.0 and r["mean_error_m"] < 0.3  # 0.59 m and 0.19 m, seed fixed
    assert r["fallbacks"] == 0 and r["command_bound_violations"] == 0


def test_the_default_campaign_flies_n_10_per_cell_for_every_label():
    # #23 point 4: N = 10 per cell, gp-nmpc included (it flew 5); the quick campaign stays small
    cfg = FaultCampaignConfig()
    jobs = FaultCampaign().jobs(cfg, RunContext())
    cells = Counter((j.row_name, j.label) for j in jobs)
    assert {lab for _, lab in cells} >= {"gp-nmpc", "pid", "nmpc-nmhe", "cascade"}
    assert set(cells.values()) == {10}, {k: n for k, n in cells.items() if n != 10}
    assert cells[("frozen-sensor", "gp-nmpc")] == 10
    quick = FaultCampaign().quick_config(cfg)
    assert len(FaultCampaign().jobs(quick, RunContext())) <= 30
    # a shorter campaign may still fly gp-nmpc fewer times
    few = Counter(j.label for j in FaultCampaign().jobs(replace(cfg, gp_runs=3), RunContext()))
    assert few["gp-nmpc"] == 3 * len(cfg.kinds)
