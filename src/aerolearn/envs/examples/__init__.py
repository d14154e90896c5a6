"""Runnable examples of :mod:`aerolearn.envs` (``python -m aerolearn.envs.examples.ppo_hover``).

They need the ``rl`` extra (Gymnasium and Stable-Baselines3): ``pip install 'aerolearn[rl]'``.
"""
