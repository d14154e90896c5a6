"""A run label whose controller raises ends its own runs, not the experiment: gp/*, level studies."""

import warnings
from dataclasses import replace

import numpy as np
import pytest

from aerolearn.experiments import catalog, flight
from aerolearn.experiments.base import RunContext, failed_runs


def _quick_run(name, tmp_path, **changes):
    """Experiment ``name``'s quick run with ``changes`` to its configuration (warnings off)."""
    exp = catalog.get(name)
    cfg = replace(exp.quick_config(exp.default_config()), **changes)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return exp.run(cfg, RunContext(seed=0, quick=True, progress=False, out_dir=tmp_path))


def test_gp_wind_wall_keeps_the_runs_flown_beside_a_raising_label(raiser_label, tmp_path):
    label = raiser_label()
    res = _quick_run("gp/wind-wall", tmp_path, controllers=("nmpc", label), thesis_nmhe=False)
    assert res.runs[label]["exit_status"] == "error"
    assert res.runs["nmpc"]["exit_status"] == "ok"


def test_a_level_study_keeps_its_flights_beside_a_raising_label(raiser_label, tmp_path):
    label = raiser_label()
    res = _quick_run("nmhe/wind-levels", tmp_path, controllers=("nmpc", label))
    bad = failed_runs(res.runs)
    assert list(bad) == [label] and "planted failure" in bad[label]
    assert res.runs["nmpc"]["exit_status"] == "ok"
    assert all(
        np.isfinite(v) for v in res.runs["nmpc"]["euclidean_error_mean_m_per_level"].values()
    )


def test_an_slflc_level_study_keeps_its_flights_beside_a_raising_label(raiser_label, tmp_path):
    label = raiser_label()
    res = _quick_run("slflc/mass-levels", tmp_path, controllers=("flc", label))
    bad = failed_runs(res.runs)
    assert bad and all(k.startswith(label) for k in bad)
    assert all("planted failure" in why for why in bad.values())


@pytest.mark.parametrize(
    "name", ["slflc/wind-hover", "slflc/ground-effect", "slflc/mass-variation"]
)
def test_a_raising_flc_leaves_the_sl_flc_row_and_the_thesis_table(name, monkeypatch, tmp_path):
    # one mechanism (flight.guarded) catches every label's flight; the ch. 4 thesis rows, which
    # compare flc with sl-flc, skip the label that raised instead of ending the experiment
    real = flight.fly_scenario

    def fly_or_raise(label, *args, **kw):
        if label == "flc":
            raise RuntimeError("planted failure")
        return real(label, *args, **kw)

    monkeypatch.setattr(flight, "fly_scenario", fly_or_raise)
    res = _quick_run(name, tmp_path)
    assert res.runs["flc"]["exit_status"] == "error"
    assert "planted failure" in res.runs["flc"]["error"]
    assert res.runs["sl-flc"]["exit_status"] == "ok"
    assert failed_runs(res.runs).keys() == {"flc"}
    assert res.thesis and all("sl-flc" in row.ours for row in res.thesis)
