"""`aerolearn run --beside PROFILE`: the same experiment on the other world, in one report."""

import json

import pytest

from aerolearn.errors import ConfigError
from aerolearn.experiments.catalog import get
from aerolearn.experiments.run import beside_config, run_experiment
from aerolearn.scenarios import with_profile
from aerolearn.sim.profile import PlantProfile


def test_beside_is_refused_before_anything_flies():
    # an experiment without a plant, and a configuration that already flies the profile
    with pytest.raises(ConfigError, match=r"--beside: the experiment 'slflc/second-order' flies"):
        beside_config(
            "slflc/second-order", get("slflc/second-order").default_config(), PlantProfile.IDEAL
        )
    ideal = with_profile(get("nmhe/payload-drop").default_config(), PlantProfile.IDEAL)
    with pytest.raises(ConfigError, match=r"--beside ideal: .* already flies 'ideal'"):
        beside_config("nmhe/payload-drop", ideal, PlantProfile.IDEAL)
    # the scenario experiment's profile (None: the scenario file's own) is a plant profile
    other = beside_config("scenario", get("scenario").default_config(), PlantProfile.IDEAL)
    assert other.profile is PlantProfile.IDEAL


def test_the_report_shows_thesis_flight_and_ideal_side_by_side(tmp_path):
    report = run_experiment(
        "nmhe/payload-drop", quick=True, out=tmp_path, progress=False, beside=PlantProfile.IDEAL
    )
    doc = json.loads((tmp_path / "metrics.json").read_text())
    sub = json.loads((tmp_path / "beside-ideal" / "metrics.json").read_text())
    assert doc["plant"]["profile"] == "flight" and sub["plant"]["profile"] == "ideal"
    assert doc["beside"]["profile"] == "ideal"
    assert doc["beside"]["report"] == "beside-ideal/report.md"
    assert (tmp_path / "beside-ideal" / "report.md").exists()
    assert doc["beside"]["failed_runs"] == {}
    # the extra column is the other run's own numbers, row by row
    theirs = {r["quantity"]: r["ours"] for r in sub["thesis"]}
    assert doc["thesis"] and all(r["beside"] == theirs[r["quantity"]] for r in doc["thesis"])
    # the worlds differ: the NMPC-NMHE errors are not the same on both
    rows = {r["quantity"]: r for r in doc["thesis"]}
    nmhe = rows["case 1: Euclidean error NMPC-NMHE [cm]"]
    assert nmhe["ours"] != nmhe["beside"]
    assert (
        doc["runs"]["nmpc-nmhe"]["euclidean_error_mean_m"]
        != (doc["beside"]["runs"]["nmpc-nmhe"]["euclidean_error_mean_m"])
    )
    text = report.read_text()
    assert "| quantity | thesis | ours on `flight` | ours on `ideal` |" in text
    assert f"| {nmhe['quantity']} | {nmhe['thesis']} | {nmhe['ours']} | {nmhe['beside']} |" in text
    assert "## The same flights on `ideal`" in text


def test_a_failure_on_the_other_world_sets_the_exit_status(tmp_path, monkeypatch, capsys):
    from aerolearn import cli
    from aerolearn.experiments import run as run_mod

    doc = {
        "runs": {"nmpc": {"euclidean_error_mean_m": 0.05, "z_error_mean_m": 0.01}},
        "failed_runs": {},
        "beside": {
            "profile": "ideal",
            "report": "beside-ideal/report.md",
            "runs": {"nmpc": {}},
            "failed_runs": {"nmpc": "diverged"},
        },
    }
    (tmp_path / "metrics.json").write_text(json.dumps(doc))
    seen = {}

    def fake_run(name, **kw):
        seen.update(kw)
        return tmp_path / "report.md"

    monkeypatch.setattr(run_mod, "run_experiment", fake_run)
    code = cli.main(["run", "nmhe/payload-drop", "--quick", "--beside", "ideal", "--no-progress"])
    out = capsys.readouterr().out
    assert seen["beside"] is PlantProfile.IDEAL
    assert code == cli.EXIT_RUNS_FAILED
    assert "1 of 2 runs did not pass: nmpc on ideal (diverged)" in out


def test_the_scenario_experiment_takes_a_profile(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text('scenario = "payload-drop-circle"\ncontrollers = ["pid"]\nprofile = "ideal"\n')
    run_experiment("scenario", cfg, quick=True, out=tmp_path / "ideal", progress=False)
    doc = json.loads((tmp_path / "ideal" / "metrics.json").read_text())
    assert doc["plant"]["profile"] == "ideal"
    cfg.write_text('scenario = "payload-drop-circle"\ncontrollers = ["pid"]\n')
    run_experiment("scenario", cfg, quick=True, out=tmp_path / "own", progress=False)
    doc = json.loads((tmp_path / "own" / "metrics.json").read_text())
    assert doc["plant"]["profile"] == "flight"  # the shipped scenario's own
