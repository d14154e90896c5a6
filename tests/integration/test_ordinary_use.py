"""Nothing a user does loses a run (issue 23): repeats of every metric kind, resume, exit statuses,
one run per output directory, atomic artefacts and a full disk, a controller that raises."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from aerolearn import atomic
from aerolearn.cli import EXIT_ERROR, EXIT_OUTPUT, EXIT_RUNS_FAILED, main
from aerolearn.errors import DiskFullError, OutputBusyError
from aerolearn.experiments import aggregation
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    FailurePolicy,
    RunContext,
    failed_runs,
    register,
)
from aerolearn.experiments.catalog import get
from aerolearn.experiments.run import run_experiment
from aerolearn.experiments.studies import LEVEL_STUDY_POLICY

SRC = Path(__file__).resolve().parents[2] / "src"


# ------------------------------------------------------------------ a cheap experiment of each kind
@dataclass(frozen=True)
class ToyConfig:
    """A configuration of the toy experiment: what its one run reports."""

    status: str = "ok"


#: the seeds of the toy's runs so far; the toy raises StudyInterruptedError at call STOP_AT[0]
#: (0: never), as a user's ^C or a kill would end a study
CALLS: list[int] = []
STOP_AT = [0]


class StudyInterruptedError(Exception):
    """The interruption of a study (raised by the toy experiment)."""


@register
class ToyExperiment(Experiment):
    """``test/toy``: no flight, every metric kind of the real experiments, in a millisecond."""

    name: ClassVar[str] = "test/toy"
    description: ClassVar[str] = "metrics of every kind (tests)"
    config_cls: ClassVar[type] = ToyConfig

    def run(self, cfg: ToyConfig, ctx: RunContext) -> ExperimentResult:
        CALLS.append(ctx.seed)
        if STOP_AT[0] and len(CALLS) == STOP_AT[0]:
            raise StudyInterruptedError
        x = float(np.random.default_rng(ctx.seed).normal())
        run = {
            "exit_status": cfg.status,
            "euclidean_error_mean_m": 0.1 + 0.01 * x,
            "abs_error_mean_m": [x, 2 * x, 3 * x],
            "constraint_violations": {"count": 0, "max": 0.0},
            # a list of tables, as nmhe/payload-drop's
            "mass_check_3s_after_drops": [
                {"t_s": 3.0, "estimate_kg": 1.4 + 0.01 * x, "rel_error": abs(0.01 * x)},
                {"t_s": 8.0, "estimate_kg": 1.3, "rel_error": 0.02},
            ],
            "recipe_notes": ["a note"],
            "converged": True,
        }
        return ExperimentResult(runs={"toy": run, "other": dict(run, exit_status="ok")})


@register
class ToyCampaign(ToyExperiment):
    """``test/toy-campaign``: a study whose runs are expected to fail (as the fault campaign)."""

    name: ClassVar[str] = "test/toy-campaign"
    failure_policy: ClassVar[FailurePolicy] = FailurePolicy.NO_EXCEPTION_NO_NON_FINITE


@pytest.fixture(autouse=True)
def _no_progress(monkeypatch):
    monkeypatch.setenv("AEROLEARN_NO_PROGRESS", "1")
    CALLS.clear()
    STOP_AT[0] = 0


def _toml(path: Path, text: str) -> str:
    path.write_text(text)
    return str(path)


# ----------------------------------------------------------------------------------- repeats
def test_aggregate_combines_lists_of_tables_per_index_and_field():
    runs = [
        {
            "exit_status": "ok",
            "checks": [{"t_s": 3.0, "rel_error": 0.1}, {"t_s": 6.0, "rel_error": 0.3}],
            "abs": [1.0, 2.0],
            "uneven": [1.0, 2.0, 3.0][: 2 + i],
            "flag": i == 0,
            "names": ["a", "b"],
        }
        for i in range(2)
    ]
    agg = aggregation.aggregate(runs)["metrics"]
    assert agg["checks.0.rel_error"]["mean"] == pytest.approx(0.1)
    assert agg["checks.1.t_s"]["values"] == [6.0, 6.0]
    assert agg["abs"]["mean"] == [1.0, 2.0]
    assert agg["uneven"] == {"values": [[1.0, 2.0], [1.0, 2.0, 3.0]], "mean": None, "std": None}
    assert agg["flag"]["counts"] == {"True": 1, "False": 1}
    assert agg["names"]["values"] == [["a", "b"], ["a", "b"]]
    assert agg["exit_status"]["counts"] == {"ok": 2}


def test_repeats_aggregate_every_metric_kind_and_resume_after_an_interruption(tmp_path):
    out = tmp_path / "out"
    STOP_AT[0] = 3
    with pytest.raises(StudyInterruptedError):
        run_experiment("test/toy", repeats=4, out=out, progress=False)
    assert len(list((out / "checkpoints").glob("*.pkl"))) == 1  # repeat 1 of 1..3 is stored
    CALLS.clear()
    STOP_AT[0] = 0
    run_experiment("test/toy", repeats=4, out=out, progress=False, resume=True)
    assert len(CALLS) == 3  # the first flight and repeats 2, 3 again; repeat 1 from its checkpoint
    doc = json.loads((out / "metrics.json").read_text())
    m = doc["runs"]["toy"]["metrics"]
    assert len(m["mass_check_3s_after_drops.0.estimate_kg"]["values"]) == 4
    assert m["mass_check_3s_after_drops.1.rel_error"]["mean"] == pytest.approx(0.02)
    assert len(m["abs_error_mean_m"]["mean"]) == 3
    assert m["exit_status"]["counts"] == {"ok": 4}
    assert not (out / "checkpoints").exists()


@pytest.mark.slow
def test_payload_drop_repeats_through_the_cli(tmp_path, capsys):
    out = tmp_path / "pd"
    args = ["run", "nmhe/payload-drop", "--quick", "--repeats", "2", "--workers", "1"]
    assert main([*args, "--out", str(out), "--no-progress"]) == 0
    m = json.loads((out / "metrics.json").read_text())["runs"]["nmpc-nmhe"]["metrics"]
    assert len(m["mass_check_3s_after_drops.0.rel_error"]["values"]) == 2


# ------------------------------------------------------------------------------ exit statuses
def test_run_exits_3_naming_the_runs_that_did_not_end_ok(tmp_path, capsys):
    cfg = _toml(tmp_path / "c.toml", 'status = "diverged"\n')
    out = tmp_path / "o"
    assert main(["run", "test/toy", "--config", cfg, "--out", str(out)]) == EXIT_RUNS_FAILED
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == "1 of 2 runs did not pass: toy (diverged)"
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["failed_runs"] == {"toy": "diverged"}
    assert "did not pass" in (out / "report.md").read_text()
    args = ["run", "test/toy", "--config", cfg, "--out", str(out), "--allow-failures"]
    assert main(args) == 0
    assert "--allow-failures" in capsys.readouterr().out
    # repeats: the counts name how many repeats failed
    assert main(["run", "test/toy", "--config", cfg, "--out", str(out), "--repeats", "2"]) == 3
    assert "toy (diverged in 2 of 2 repeats)" in capsys.readouterr().out
    assert main(["run", "test/toy", "--out", str(out)]) == 0


def test_a_campaign_that_expects_failures_fails_only_on_a_raise_or_a_non_finite_command(
    tmp_path,
):
    cfg = _toml(tmp_path / "c.toml", 'status = "crash"\n')
    assert main(["run", "test/toy-campaign", "--config", cfg, "--out", str(tmp_path / "o")]) == 0
    policy = FailurePolicy.NO_EXCEPTION_NO_NON_FINITE
    assert get("faults/campaign").failure_policy is policy
    cell = {"runs": 10, "survived": 3, "statuses": {"ok": 3, "crash": 7}, "exceptions": 0}
    assert failed_runs({"frozen/pid": {**cell, "non_finite_commands": 0}}, policy) == {}
    bad = failed_runs(
        {
            "a": {**cell, "exceptions": 2, "non_finite_commands": 0},
            "b": {**cell, "non_finite_commands": 5},
        },
        policy,
    )
    assert bad == {"a": "raised in 2 runs", "b": "5 non-finite commands"}
    assert failed_runs({"a": {"exit_status": "crash"}}) == {"a": "crash"}
    # the declared policy is what lets the campaign's losses pass: by default they fail
    lost = {"frozen/pid": {**cell, "non_finite_commands": 0}}
    assert failed_runs(lost) == {"frozen/pid": "crash in 7 of 10 runs"}


@pytest.mark.parametrize(
    "name",
    ["nmhe/payload-drop-levels", "nmhe/wind-levels", "slflc/mass-levels", "slflc/wind-levels"],
)
def test_a_level_study_declares_that_a_diverged_repeat_fails(name):
    # a level study measures errors at levels inside the controllers' envelope (studies.py's
    # LEVEL_STUDY_POLICY): a diverged repeat is a failure a script sees, unlike a campaign's loss
    exp = get(name)
    assert exp.failure_policy is LEVEL_STUDY_POLICY
    row = {"exit_status": {"counts": {"ok": 9, "diverged": 1}}, "euclidean_error_mean_m": 0.1}
    assert failed_runs({"nmpc@level 3": row}, exp.failure_policy) == {
        "nmpc@level 3": "diverged in 1 of 10 repeats"
    }
    assert failed_runs({"nmpc@level 3": row}, FailurePolicy.NO_EXCEPTION_NO_NON_FINITE) == {}


# ------------------------------------------------------------------- a controller that raises
def test_a_user_controller_that_raises_ends_only_its_own_label(tmp_path, capsys, raiser_label):
    raiser_label(0.2)
    cfg = _toml(tmp_path / "c.toml", 'controllers = ["test-raiser", "pid"]\nlaps = 0.2\n')
    out = tmp_path / "o"
    code = main(["run", "pid/circle", "--quick", "--config", cfg, "--out", str(out)])
    assert code == EXIT_RUNS_FAILED
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[-1] == (
        "1 of 2 runs did not pass: test-raiser (error: RuntimeError: planted failure)"
    )
    assert "Euclidean [cm]" in printed[1]  # the headline table, with pid's errors in it
    assert any(line.startswith("pid ") and line.rstrip().endswith(" ok") for line in printed)
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["runs"]["test-raiser"]["exit_status"] == "error"
    assert doc["runs"]["test-raiser"]["error"] == "RuntimeError: planted failure"
    assert doc["runs"]["pid"]["exit_status"] == "ok"  # flown after the raise, and reported
    report = (out / "report.md").read_text()
    assert "| test-raiser | – | – | – | error: RuntimeError: planted failure |" in report
    assert (out / "logs" / "pid.npz").exists() and not (out / "logs" / "test-raiser.npz").exists()


# ------------------------------------------------------------------ one run per output directory
_HOLD = """
import sys, time
from aerolearn.atomic import file_lock
with file_lock(sys.argv[1], blocking=False):
    print("held", flush=True)
    time.sleep(60)
"""


def test_a_second_run_on_one_out_is_refused_and_leaves_the_first_runs_checkpoints(tmp_path, capsys):
    out = tmp_path / "o"
    ckpt = out / "checkpoints"
    ckpt.mkdir(parents=True)
    (ckpt / "first-run.pkl").write_bytes(b"finished work of the first run")
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(out / ".aerolearn.lock")],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputBusyError, match=rf"pid {holder.pid}\b"):
            run_experiment("test/toy", out=out, repeats=2, progress=False)
        assert main(["run", "test/toy", "--out", str(out)]) == EXIT_OUTPUT
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"pid {holder.pid}" in err and str(out) in err
        assert (ckpt / "first-run.pkl").read_bytes() == b"finished work of the first run"
        assert CALLS == []  # refused before anything ran
    finally:
        holder.kill()
        holder.wait()
    # the lock goes with its holder: the next run proceeds
    assert main(["run", "test/toy", "--out", str(out)]) == 0


# --------------------------------------------------------------------- atomic writes, full disk
def test_atomic_write_replaces_whole_or_not_at_all(tmp_path, monkeypatch):
    p = tmp_path / "a" / "metrics.json"
    atomic.write_text(p, "old\n")
    real_open = open

    def full_disk(fd, mode, **kw):
        fh = real_open(fd, mode, **kw)
        write = fh.write

        def torn(data):
            write(data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")

        fh.write = torn
        return fh

    monkeypatch.setattr(atomic, "open", full_disk, raising=False)
    with pytest.raises(DiskFullError, match=r"metrics\.json"):
        atomic.write_text(p, "new content\n")
    assert p.read_text() == "old\n"
    assert sorted(x.name for x in p.parent.iterdir()) == ["metrics.json"]


def test_a_full_disk_is_one_line_exit_4_and_no_torn_artefact(tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    assert main(["run", "pid/circle", "--quick", "--out", str(out), "--no-progress"]) == 0
    before = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    real_open = open

    def full_disk(fd, mode, **kw):
        fh = real_open(fd, mode, **kw)
        write = fh.write

        def torn(data):
            if len(data) > 8:
                write(data[: len(data) // 2])
                raise OSError(errno.ENOSPC, "No space left on device")
            return write(data)

        fh.write = torn
        return fh

    monkeypatch.setattr(atomic, "open", full_disk, raising=False)
    args = ["run", "pid/circle", "--quick", "--seed", "1", "--out", str(out), "--no-progress"]
    assert main(args) == EXIT_OUTPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no space left" in err.lower()
    after = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before  # every artefact is the previous run's, whole; no temporary left


# ------------------------------------------------------------------------ the solver cache lock
_COMPILE = """
import sys, time
from pathlib import Path
import casadi as ca
from aerolearn.ocp.cache import compiled_function
x = ca.SX.sym("x", 2)
f = ca.Function("issue23_f", [x], [ca.sin(x) * 3.0])
print("ready", flush=True)
while not Path(sys.argv[1]).exists():
    time.sleep(0.01)
g = compiled_function(f, "issue23-key")
print(float(g([0.5, 0.0])[0]), flush=True)
"""


def test_two_processes_compiling_one_key_into_an_empty_cache_both_succeed(tmp_path):
    import shutil

    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        pytest.skip("no C compiler")
    # a compiler that logs each call and takes a second: without the lock both processes compile
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "gcc-calls.log"
    wrapper = bin_dir / "gcc"
    wrapper.write_text(f'#!/bin/sh\necho "$$" >> {log}\nsleep 1\nexec {gcc} "$@"\n')
    wrapper.chmod(0o755)
    env = {
        **os.environ,
        "PYTHONPATH": str(SRC),
        "AEROLEARN_CACHE": str(tmp_path / "cache"),
        "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
    }
    go = tmp_path / "go"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _COMPILE, str(go)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for _ in range(2)
    ]
    for p in procs:
        assert p.stdout.readline().strip() == "ready"
    go.touch()
    results = [p.communicate(timeout=300) for p in procs]
    for p, (so, se) in zip(procs, results, strict=True):
        assert p.returncode == 0, se
        assert float(so.strip()) == pytest.approx(3.0 * np.sin(0.5))
    assert len(log.read_text().split()) == 1  # compiled once; the other process waited and reused


# -------------------------------------------------------- validation before any flight (CLI)
def test_inverted_mass_bounds_exit_2_within_10_s_naming_the_key(tmp_path):
    cfg = _toml(tmp_path / "c.toml", "[learning]\nmass_bounds = [2.0, 1.0]\n")
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "aerolearn.cli", "run", "nmhe/payload-drop", "--config", cfg,
         "--out", str(tmp_path / "o"), "--no-progress"],
        capture_output=True, text=True, env=env, timeout=60,
    )  # fmt: skip
    elapsed = time.monotonic() - t0
    assert proc.returncode == EXIT_ERROR, proc.stderr
    assert "learning.mass_bounds" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "BoundsWarning" not in proc.stderr
    assert elapsed < 10.0
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_an_infeasible_scenario_is_refused_before_the_flight_naming_the_speed(tmp_path, capsys):
    circle = (
        Path(__file__).resolve().parents[2] / "src/aerolearn/scenarios/circle.toml"
    ).read_text()
    for ramp in ("0.0", "2.0"):
        text = circle.replace("speed = 1.0", "speed = 1e6").replace("ramp = 2.0", f"ramp = {ramp}")
        text = text.replace("duration = 30.274333882308138\n", "")
        sc = _toml(tmp_path / f"fast-{ramp}.toml", text)
        code = main(["run", "--scenario", sc, "--controllers", "pid", "--out", str(tmp_path / "o")])
        assert code == EXIT_ERROR
        err = capsys.readouterr().err
        assert "speed: 1e+06 m/s is a speed no multirotor can reach" in err
        assert "ramp:" not in err and len(err.strip().splitlines()) == 1
