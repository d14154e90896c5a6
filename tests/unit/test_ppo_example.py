"""The PPO example of aerolearn.envs: a quick run writes its artefacts; the slow test trains it for
the full budget and checks that the policy beats the open-loop hover trim and holds the point."""

from __future__ import annotations

import json
import math

import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")

from aerolearn.envs.examples import ppo_hover

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_a_quick_run_writes_the_metrics_and_the_learning_curve(tmp_path):
    out = tmp_path / "ppo"
    assert ppo_hover.main(["--out", str(out), "--steps", "300", "--eval-episodes", "2"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    for k in ("trained_return", "trim_return", "pid_return", "trained_max_error_m"):
        assert isinstance(m[k], float) and math.isfinite(m[k]), k
    assert m["steps"] >= 300 and m["eval_seeds"] == [10_000, 10_001]
    assert m["episode_steps"] == 500 and m["vehicle"] == "quad-micro"
    # the baselines do what they are: the PID holds the point, the open-loop trim drifts off
    pid, trim = m["episodes"]["pid"], m["episodes"]["trim"]
    assert pid["exit_status"] == ["ok", "ok"] and pid["steps"] == [500, 500]
    assert m["pid_return"] > 450 > m["trim_return"]  # at most 500 (one per step)
    assert all(t < p for t, p in zip(trim["returns"], pid["returns"], strict=True))
    assert m["pid_max_error_m"] < 0.3 < m["trim_max_error_m"]
    assert (out / "learning_curve.png").read_bytes()[:8] == PNG_MAGIC
    assert (out / "policy.zip").is_file()
    assert not list(out.glob(".*"))  # no temporary file left behind


def test_the_command_line_refuses_a_bad_budget(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        ppo_hover.main(["--out", str(tmp_path), "--steps", "0"])
    assert e.value.code == 2 and "--steps must be >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_ppo_learns_to_hover_better_than_the_open_loop_trim(tmp_path):
    m = ppo_hover.run(tmp_path / "ppo")  # the full budget: 3 to 21 min on the shared 2 cores
    trained = m["episodes"]["trained"]
    assert m["trained_return"] > m["trim_return"]
    # over full episodes (500 steps, 10 s), never 0.3 m from the point
    assert trained["steps"] == [500] * len(m["eval_seeds"])
    assert set(trained["exit_status"]) == {"ok"}
    assert m["trained_max_error_m"] < 0.3
