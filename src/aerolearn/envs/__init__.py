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

try:
    import gymnasium as gym
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError(
        "aerolearn.envs needs Gymnasium; install the rl extra: pip install 'aerolearn[rl]'"
    ) from exc

from aerolearn.envs.flight import (
    ACTION_NAMES,
    OBSERVATION_NAMES,
    FlightEnv,
    RewardConfig,
    as_scenario,
    experiment_scenario,
    hover_scenario,
)

#: the registered IDs and the scenario each defaults to (None: :func:`hover_scenario`)
ENV_IDS: dict[str, str | None] = {
    "aerolearn/Hover-v0": None,
    "aerolearn/Track-v0": "circle",
    "aerolearn/PayloadDrop-v0": "payload-drop-circle",
    "aerolearn/Wind-v0": "wind-wall-m100",
}


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (done at import; again is a no-op)."""
    for env_id, scenario in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="aerolearn.envs.flight:FlightEnv",
            kwargs={"scenario": scenario},
        )


register_envs()

__all__ = [
    "ACTION_NAMES",
    "ENV_IDS",
    "OBSERVATION_NAMES",
    "FlightEnv",
    "RewardConfig",
    "as_scenario",
    "experiment_scenario",
    "hover_scenario",
    "register_envs",
]
