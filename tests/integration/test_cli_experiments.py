"""The command line and the experiment framework as a user drives them."""

import json

import pytest

from aerolearn.cli import main
from aerolearn.errors import ConfigError
from aerolearn.experiments.run import run_experiment

REQUIRED_RUN_KEYS = {
    "euclidean_error_mean_m",
    "path_error_mean_m",
    "z_error_mean_m",
    "abs_error_mean_m",
    "constraint_violations",
    "exit_status",
}


#: the measured step times of ``metrics.summary``'s ``compute`` (ms)
_MEASURED_COMPUTE = ("median_ms", "p99_ms", "max_ms")


def _strip_timings(x, parent=""):
    """Drop what depends on the machine's speed: timings (the measured step times of
    ``compute`` too), overrun counts, and the notes that report overruns."""
    if isinstance(x, dict):
        return {
            k: _strip_timings(v, k)
            for k, v in x.items()
            if "time" not in k
            and "overrun" not in k
            and k != "notes"
            and not (parent == "compute" and k in _MEASURED_COMPUTE)
        }
    if isinstance(x, list):
        return [_strip_timings(v) for v in x]
    return x


def test_list_and_show(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "pid/circle" in out
    assert main(["show", "pid/circle"]) == 0
    out = capsys.readouterr().out
    assert "radius = 1.5" in out and "[flight]" in out
    assert main(["show", "no/such"]) == 2


def test_pid_circle_quick_is_reproducible(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert (
        main(["run", "pid/circle", "--quick", "--seed", "3", "--out", str(a), "--no-progress"]) == 0
    )
    assert (
        main(["run", "pid/circle", "--quick", "--seed", "3", "--out", str(b), "--no-progress"]) == 0
    )
    ma = json.loads((a / "metrics.json").read_text())
    mb = json.loads((b / "metrics.json").read_text())
    assert _strip_timings(ma) == _strip_timings(mb)
    assert ma["experiment"] == "pid/circle" and ma["seed"] == 3 and ma["quick"] is True
    run = ma["runs"]["pid"]
    assert set(run) >= REQUIRED_RUN_KEYS
    assert run["exit_status"] == "ok"
    assert 0 < run["path_error_mean_m"] <= run["euclidean_error_mean_m"] < 0.3
    for png in ("trajectory.png", "errors.png", "commands.png"):
        assert (a / png).stat().st_size > 1000
    report = (a / "report.md").read_text()
    assert "| pid |" in report and "![trajectory](trajectory.png)" in report
    assert (a / "logs" / "pid.npz").exists()


def test_config_file_overrides_and_unknown_keys(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text("laps = 0.25\n[flight]\nvehicle = 'quad-micro'\n")
    out = tmp_path / "o"
    run_experiment("pid/circle", config_file=good, quick=False, out=out, progress=False)
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["config"]["laps"] == 0.25 and doc["config"]["flight"]["vehicle"] == "quad-micro"
    bad = tmp_path / "bad.toml"
    bad.write_text("lapz = 2\n")
    with pytest.raises(ConfigError, match="lapz"):
        run_experiment("pid/circle", config_file=bad, out=tmp_path / "x", progress=False)
    nested = tmp_path / "nested.toml"
    nested.write_text("[flight]\nvehicel = 'x'\n")
    with pytest.raises(ConfigError, match=r"flight\.vehicel"):
        run_experiment("pid/circle", config_file=nested, out=tmp_path / "y", progress=False)


def test_controllers_option_names_unknown_labels(tmp_path, capsys):
    code = main(
        ["run", "pid/circle", "--quick", "--controllers", "pid,warp-drive", "--out", str(tmp_path)]
    )
    assert code == 2
    assert "warp-drive" in capsys.readouterr().err


def test_repeats_aggregate_and_do_not_depend_on_workers(tmp_path):
    r1 = run_experiment(
        "pid/circle", quick=True, repeats=3, out=tmp_path / "w1", workers=1, progress=False, seed=1
    )
    r2 = run_experiment(
        "pid/circle", quick=True, repeats=3, out=tmp_path / "w2", workers=2, progress=False, seed=1
    )
    d1 = json.loads((r1.parent / "metrics.json").read_text())
    d2 = json.loads((r2.parent / "metrics.json").read_text())
    e1 = d1["runs"]["pid"]["metrics"]["euclidean_error_mean_m"]
    e2 = d2["runs"]["pid"]["metrics"]["euclidean_error_mean_m"]
    assert len(e1["values"]) == 3 and e1["values"] == e2["values"]
    assert len(set(e1["values"])) == 3  # derived seeds differ per repeat (sensor noise)
    assert e1["std"] > 0
    assert (r1.parent / "repeats_boxplot.png").exists()


def test_bench_sim_reports_real_time_factor(capsys, tmp_path):
    out = tmp_path / "sim.json"
    assert main(["bench", "sim", "--quick", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    for case in ("no disturbance", "payload + ground effect + fans"):
        r = doc[case]
        assert r["compiled"] is True and r["simulated_s"] == pytest.approx(5.0)
        # the factor is simulated time over wall time, as reported
        assert r["real_time_factor"] == pytest.approx(r["simulated_s"] / r["wall_s"])
        assert r["wall_s"] > 0
    assert "real-time factor" in capsys.readouterr().out
