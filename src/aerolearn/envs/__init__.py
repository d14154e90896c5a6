"""Gymnasium environments of aerolearn's simulator (the ``rl`` extra: ``pip install aerolearn[rl]``).

Importing this module registers the environments with Gymnasium (``gymnasium.register``);
Gymnasium 1.x has no plugin discovery, so either import it first or name it in the ID::

    import gymnasium as gym
    import aerolearn.envs  # registers aerolearn/Hover-v0, aerolearn/Track-v0, ...

    env = gym.make("aerolearn/Track-v0", scenario="payload-drop-circle", duration=5.0)
    env = gym.make("aerolearn.envs:aerolearn/Hover-v0")  # imports aerolearn.envs itself

``import aerolearn`` does not import this module, so aerolearn works without Gymnasium.

Registered IDs (:data:`ENV_IDS`; every keyword of :class:`FlightEnv` can be passed to ``make``):

* ``aerolearn/Hover-v0`` — hover at 1 m with the default vehicle (:func:`hover_scenario`)
* ``aerolearn/Track-v0`` — the shipped ``circle`` scenario (1.5 m circle at 1 m/s, tricopter)
* ``aerolearn/PayloadDrop-v0`` — the shipped ``payload-drop-circle`` (four mass steps)
* ``aerolearn/Wind-v0`` — the shipped ``wind-wall-m100`` (M100 wall survey in outdoor wind)
"""

from __future__ import annotations

import math

try:
    import gymnasium as gym
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError(
        "aerolearn.envs needs Gymnasium; install the rl extra: pip install 'aerolearn[rl]'"
    ) from exc

from aerolearn.envs.episode import (
    ACTION_NAMES,
    DEFAULT_VEHICLE,
    OBSERVATION_NAMES,
    OBSERVATION_SCALES,
    POLICY_LATENCY_S,
    EpisodeEnd,
    RewardConfig,
    SpaceKind,
    StartSpread,
    as_scenario,
    experiment_scenario,
    hover_scenario,
    with_vehicle,
)
from aerolearn.envs.flight import FlightEnv
from aerolearn.scenarios import load_shipped

#: the registered IDs and the scenario each defaults to (None: :func:`hover_scenario`)
ENV_IDS: dict[str, str | None] = {
    "aerolearn/Hover-v0": None,
    "aerolearn/Track-v0": "circle",
    "aerolearn/PayloadDrop-v0": "payload-drop-circle",
    "aerolearn/Wind-v0": "wind-wall-m100",
}
#: Hover-v0's random start: within 0.2 m of the point, up to 0.2 m/s, up to 5 deg of tilt
HOVER_START = StartSpread(position_m=0.2, velocity_mps=0.2, tilt_deg=5.0)
#: the agent's default decision rate, Hz (:class:`FlightEnv`'s ``control_rate_hz``)
_RATE_HZ = 50.0


def default_steps(env_id: str) -> int:
    """``max_episode_steps`` of a registered ID: its default episode at 50 Hz."""
    name = ENV_IDS[env_id]
    duration = hover_scenario().flight_time if name is None else load_shipped(name).flight_time
    return max(1, math.ceil(duration * _RATE_HZ - 1e-9))


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (done at import; again is a no-op)."""
    for env_id, scenario in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        kwargs: dict[str, object] = {"scenario": scenario}
        if scenario is None:
            kwargs["start"] = HOVER_START
        gym.register(
            id=env_id,
            entry_point="aerolearn.envs.flight:FlightEnv",
            kwargs=kwargs,
            max_episode_steps=default_steps(env_id),
        )


register_envs()

__all__ = [
    "ACTION_NAMES",
    "DEFAULT_VEHICLE",
    "ENV_IDS",
    "HOVER_START",
    "OBSERVATION_NAMES",
    "OBSERVATION_SCALES",
    "POLICY_LATENCY_S",
    "EpisodeEnd",
    "FlightEnv",
    "RewardConfig",
    "SpaceKind",
    "StartSpread",
    "as_scenario",
    "default_steps",
    "experiment_scenario",
    "hover_scenario",
    "register_envs",
    "with_vehicle",
]
