"""Train Stable-Baselines3's PPO on ``aerolearn/Hover-v0`` and compare it with two baselines.

Run::

    python -m aerolearn.envs.examples.ppo_hover --out runs/ppo-hover            # the full budget
    python -m aerolearn.envs.examples.ppo_hover --out runs/ppo-smoke --steps 512 --eval-episodes 2

It trains ``PPO("MlpPolicy")`` on :data:`TRAIN_ENVS` copies of ``Hover-v0`` (Gymnasium's vector
API through SB3's ``DummyVecEnv``) for ``--steps`` environment steps, then flies
:data:`EVAL_SEEDS` episodes, with the same seeds, with

* the trained policy (deterministic: the mean action),
* the open-loop hover trim (the action 0 of the normalized space),
* aerolearn's PID (:class:`aerolearn.control.pid.PidController`, its commands converted with
  :meth:`aerolearn.envs.FlightEnv.action_of`),

and writes into ``--out``:

* ``metrics.json``: ``trained_return``, ``trim_return``, ``pid_return`` (mean episode returns),
  ``trained_max_error_m`` (largest true position error of the trained policy over its whole
  evaluation episodes, m), per-episode figures, the hyper-parameters, the steps and the wall time;
* ``learning_curve.png``: the return of the training episodes against the steps, with the two
  baselines' evaluation returns;
* ``policy.zip``: the trained policy (``PPO.load``).
"""

from __future__ import annotations

import argparse
import io
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor

import aerolearn.envs  # noqa: F401  (registers the IDs)
from aerolearn.atomic import atomic_open, write_bytes, write_text
from aerolearn.control.pid import PidController
from aerolearn.envs.flight import FlightEnv
from aerolearn.models.layout import POS

ENV_ID = "aerolearn/Hover-v0"
#: copies of the environment stepped side by side during training
TRAIN_ENVS = 2
#: seeds of the evaluation episodes (none of them is a training episode's seed)
EVAL_SEEDS: tuple[int, ...] = tuple(range(10_000, 10_010))
#: the full training budget, environment steps
DEFAULT_STEPS = 200_000


@dataclass(frozen=True)
class PPOSettings:
    """PPO's hyper-parameters here (SB3 names; see the docs page for what was tried).

    SB3's defaults but for the rollout (``n_steps`` per copy on :data:`TRAIN_ENVS` copies: 2048
    steps per update, as SB3's default on one) and ``batch_size`` (256 instead of 64: a quarter of
    the gradient steps per update, for the 2-core budget).

    Attributes
    ----------
    n_steps : steps per environment between updates
    batch_size : minibatch size
    n_epochs : passes over each rollout
    learning_rate : Adam step size
    gamma : discount per step (50 Hz: 0.99 looks ~2 s ahead)
    gae_lambda : GAE's lambda
    clip_range : PPO's ratio clip
    ent_coef : entropy bonus
    log_std_init : initial log standard deviation of the Gaussian policy (normalized action units)
    net_arch : hidden layers of the policy and value networks
    """

    n_steps: int = 1024
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    log_std_init: float = 0.0
    net_arch: tuple[int, ...] = (64, 64)


def evaluate(
    env: gym.Env,
    act: Callable[[np.ndarray, dict[str, Any], FlightEnv], np.ndarray],
    seeds: Sequence[int],
    reset_policy: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Fly one episode per seed with ``act(obs, info, env)`` (``reset_policy`` before each).

    Returns the mean return, and per episode the return, the largest true position error (m),
    the exit status and the number of steps.
    """
    u = cast(FlightEnv, env.unwrapped)  # gymnasium types it Env; ENV_ID makes a FlightEnv
    returns, max_err, ends, lengths = [], [], [], []
    for s in seeds:
        if reset_policy is not None:
            reset_policy()
        obs, info = env.reset(seed=int(s))
        total, worst, n = 0.0, 0.0, 0
        while True:
            obs, r, term, trunc, info = env.step(act(obs, info, u))
            total += float(r)
            n += 1
            ref = u.scenario.reference.evaluate(info["t"]).pos[0]
            worst = max(worst, float(np.linalg.norm(info["state"][POS] - ref)))
            if term or trunc:
                break
        returns.append(total)
        max_err.append(worst)
        ends.append(info["exit_status"])
        lengths.append(n)
    return {
        "mean_return": float(np.mean(returns)),
        "returns": returns,
        "max_error_m": max_err,
        "exit_status": ends,
        "steps": lengths,
    }


def _learning_curve(
    path: Path, steps: np.ndarray, returns: np.ndarray, baselines: dict[str, float], n_max: int
) -> None:
    fig = Figure(figsize=(6.4, 3.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    if len(returns):
        ax.plot(steps, returns, ".", color="C0", ms=2, alpha=0.35, label="training episode")
        k = max(1, min(20, len(returns) // 5))
        smooth = np.convolve(returns, np.ones(k) / k, mode="valid")
        ax.plot(steps[k - 1 :], smooth, color="C0", lw=1.6, label=f"mean of {k} episodes")
    for (name, value), color in zip(baselines.items(), ("C3", "C2", "C1"), strict=False):
        ax.axhline(value, color=color, ls="--", lw=1.2, label=f"{name} (evaluation)")
    ax.axhline(n_max, color="0.5", ls=":", lw=1, label=f"most a surviving episode earns ({n_max})")
    ax.set(xlabel="environment steps", ylabel="episode return", title=f"PPO on {ENV_ID}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="lower right")
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, dpi=110, format="png")


def run(
    out: str | Path,
    steps: int = DEFAULT_STEPS,
    seed: int = 0,
    settings: PPOSettings | None = None,
    eval_seeds: Sequence[int] = EVAL_SEEDS,
) -> dict[str, Any]:
    """Train, evaluate and write the artefacts into ``out`` (see the module docstring).

    ``steps`` is the training budget in environment steps (at least one rollout of
    ``TRAIN_ENVS * n_steps`` is collected); ``seed`` seeds PPO and the training episodes.
    Returns the metrics written to ``metrics.json``.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps!r}")
    ps = settings or PPOSettings()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    n_steps = min(ps.n_steps, max(8, -(-steps // TRAIN_ENVS)))
    rollout = n_steps * TRAIN_ENVS  # a short budget: one smaller rollout, one minibatch
    batch = ps.batch_size if rollout % ps.batch_size == 0 else rollout
    venv = make_vec_env(ENV_ID, n_envs=TRAIN_ENVS, seed=seed)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=batch,
        n_epochs=ps.n_epochs,
        learning_rate=ps.learning_rate,
        gamma=ps.gamma,
        gae_lambda=ps.gae_lambda,
        clip_range=ps.clip_range,
        ent_coef=ps.ent_coef,
        policy_kwargs={"log_std_init": ps.log_std_init, "net_arch": list(ps.net_arch)},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    train_s = time.perf_counter() - t0
    # the training episodes of every copy, in the order they ended
    ep_steps: list[int] = []
    ep_returns: list[float] = []
    for e in venv.envs:  # type: ignore[attr-defined]  # make_vec_env gives a DummyVecEnv
        mon = e if isinstance(e, Monitor) else None
        assert mon is not None, "make_vec_env wraps each copy in a Monitor"
        lens = np.cumsum(mon.get_episode_lengths()) * TRAIN_ENVS
        ep_steps.extend(int(v) for v in lens)
        ep_returns.extend(float(v) for v in mon.get_episode_rewards())
    order = np.argsort(ep_steps, kind="stable")
    curve_steps = np.asarray(ep_steps, dtype=float)[order]
    curve_returns = np.asarray(ep_returns, dtype=float)[order]
    venv.close()

    env = gym.make(ENV_ID)
    trained = evaluate(
        env, lambda obs, info, u: model.predict(obs, deterministic=True)[0], eval_seeds
    )
    trim = evaluate(env, lambda obs, info, u: np.zeros(4, dtype=np.float32), eval_seeds)
    u = cast(FlightEnv, env.unwrapped)  # gymnasium types it Env; ENV_ID makes a FlightEnv
    pid = PidController(vehicle=u.vehicle)
    pid_eval = evaluate(
        env,
        lambda obs, info, u: u.action_of(
            pid.step(info["t"], info["measurement"], u.scenario.reference, None).command
        ),
        eval_seeds,
        reset_policy=pid.reset,
    )
    env.close()
    metrics = {
        "env_id": ENV_ID,
        "vehicle": u.vehicle.name,
        "steps": int(model.num_timesteps),
        "requested_steps": int(steps),
        "seed": int(seed),
        "train_envs": TRAIN_ENVS,
        "train_wall_s": train_s,
        "ppo": asdict(ps),
        "eval_seeds": [int(s) for s in eval_seeds],
        "episode_steps": u.n_steps,
        "trained_return": trained["mean_return"],
        "trim_return": trim["mean_return"],
        "pid_return": pid_eval["mean_return"],
        "trained_max_error_m": float(max(trained["max_error_m"])),
        "trim_max_error_m": float(max(trim["max_error_m"])),
        "pid_max_error_m": float(max(pid_eval["max_error_m"])),
        "episodes": {"trained": trained, "trim": trim, "pid": pid_eval},
        "training_episodes": len(curve_returns),
    }
    _learning_curve(
        out / "learning_curve.png",
        curve_steps,
        curve_returns,
        {"open-loop hover trim": trim["mean_return"], "PID": pid_eval["mean_return"]},
        u.n_steps,
    )
    policy = io.BytesIO()
    model.save(policy)
    write_bytes(out / "policy.zip", policy.getvalue())
    write_text(out / "metrics.json", json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    return metrics


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``--out DIR [--steps N] [--seed S] [--eval-episodes K]``."""
    ap = argparse.ArgumentParser(prog="python -m aerolearn.envs.examples.ppo_hover")
    ap.add_argument("--out", required=True, help="folder for metrics.json and the figure")
    ap.add_argument(
        "--steps", type=int, default=DEFAULT_STEPS, help="training budget, environment steps"
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of PPO and the training episodes")
    ap.add_argument(
        "--eval-episodes",
        type=int,
        default=len(EVAL_SEEDS),
        help=f"evaluation episodes per policy (at most {len(EVAL_SEEDS)})",
    )
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error("--steps must be >= 1")
    if not 1 <= args.eval_episodes <= len(EVAL_SEEDS):
        ap.error(f"--eval-episodes must be in 1..{len(EVAL_SEEDS)}")
    m = run(args.out, steps=args.steps, seed=args.seed, eval_seeds=EVAL_SEEDS[: args.eval_episodes])
    print(
        f"trained {m['trained_return']:.1f}, open-loop trim {m['trim_return']:.1f}, "
        f"PID {m['pid_return']:.1f} (mean return over {len(m['eval_seeds'])} episodes); "
        f"trained max error {m['trained_max_error_m']:.3f} m; {m['steps']} steps in "
        f"{m['train_wall_s']:.0f} s -> {Path(args.out) / 'metrics.json'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
