"""``nmhe/cascade-square`` in quick mode: runs, bounded commands, learning helps (§3.4.2)."""

from __future__ import annotations

import warnings

import pytest

import aerolearn.experiments.cascade as cascade
from aerolearn.config import from_mapping
from aerolearn.errors import ConfigError
from aerolearn.experiments import base
from aerolearn.experiments.base import RunContext


@pytest.fixture(scope="module")
def result():
    exp = base.get("nmhe/cascade-square")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return exp.run(exp.quick_config(exp.default_config()), RunContext(seed=0, progress=False))


def test_quick_runs_ok_within_bounds(result):
    assert set(result.runs) == {"cascade", "cascade-nmhe"}
    for label, run in result.runs.items():
        assert run["exit_status"] == "ok", label
        assert run["constraint_violations"] == {"count": 0, "worst": 0.0, "nonfinite": 0}
        assert run["fallback_steps"] <= 5
    assert "coefficients" in result.figures
    assert any("cascade-nmhe: mean Euclidean" in r.quantity for r in result.thesis)


def test_learning_helps(result):
    nominal, learned = result.runs["cascade"], result.runs["cascade-nmhe"]
    assert learned["euclidean_error_mean_m"] < nominal["euclidean_error_mean_m"]
    for name in ("KF", "Ktau"):
        err = learned["coefficient_rel_error_mean"][name]
        assert err < 0.05 < 0.19 < nominal["coefficient_rel_error_mean"][name]


def test_config_is_toml_loadable():
    cfg = from_mapping(cascade.CascadeSquareConfig, {"laps": 1, "controllers": ["cascade"]})
    assert cfg.controllers == ("cascade",)
    with pytest.raises(ConfigError):
        from_mapping(cascade.CascadeSquareConfig, {"controllers": ["pid"]})
    with pytest.raises(ConfigError):
        from_mapping(cascade.CascadeSquareConfig, {"lapz": 1})
