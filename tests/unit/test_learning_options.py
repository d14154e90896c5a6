"""Every field of ``LearningOptions`` is checked, the error names its full key (``learning.*``) and
comes before any flight (issue 23: the checks sat after a ``return``)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from aerolearn.cli import EXIT_ERROR, main
from aerolearn.config import from_mapping
from aerolearn.errors import ConfigError
from aerolearn.recipes import LearningOptions

#: field -> (a bad TOML value, a bad value given directly to the dataclass)
BAD = {
    "backend": ('"acados-x"', "acados"),
    "nmpc_rate_hz": ("-50.0", -50.0),
    "nmhe_rate_hz": ("0.0", math.nan),
    "nmhe_params": ('"m,Fz"', "m"),
    "mass_bounds": ("[2.0, 1.0]", (2.0, 1.0)),
    "force_bound": ("-4.0", 0.0),
    "input_reference": ('"nope"', "feedforward"),
    "nmpc_weights": ('"thesis-4"', "thesis-5"),
    "solve_budget_ms": ("0.0", -1.0),
}


def test_every_field_has_a_case():
    assert set(BAD) == {f.name for f in dataclasses.fields(LearningOptions)}


@pytest.mark.parametrize("field", sorted(BAD))
def test_a_bad_value_given_directly_names_the_full_key(field):
    with pytest.raises(ConfigError, match=rf"^learning\.{field}\b"):
        LearningOptions(**{field: BAD[field][1]})


@pytest.mark.parametrize("field", sorted(BAD))
def test_a_bad_toml_value_exits_2_naming_the_full_key_before_any_flight(
    field, tmp_path, monkeypatch, capsys
):
    def no_flight(*args, **kwargs):
        raise AssertionError("a flight started before the configuration was checked")

    monkeypatch.setattr("aerolearn.experiments.flight.simulate", no_flight)
    cfg = tmp_path / "bad.toml"
    cfg.write_text(f"[learning]\n{field} = {BAD[field][0]}\n")
    args = ["run", "nmhe/payload-drop", "--config", str(cfg), "--out", str(tmp_path / "o")]
    assert main(args) == EXIT_ERROR
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"learning.{field}" in err
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_good_values_pass_and_inverted_bounds_say_which():
    ok = from_mapping(LearningOptions, {"mass_bounds": [0.8, 2.0], "force_bound": 3.0}, "learning")
    assert ok.mass_bounds == (0.8, 2.0) and ok.force_bound == 3.0
    with pytest.raises(ConfigError, match=r"learning\.mass_bounds: need 0 < lo < hi .*\[2, 1\]"):
        from_mapping(LearningOptions, {"mass_bounds": [2.0, 1.0]}, "learning")
