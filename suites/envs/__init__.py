"""Environments of the suite: CartPole variants, the PLE games, and setting wrappers.

``make_env(task, physics)`` is the one factory the runner and the artifacts use.
"""

from __future__ import annotations

import gymnasium as gym

from suites.envs.cartpole import make_cartpole


def make_env(task, physics: dict | None = None) -> gym.Env:
    """The environment of a :class:`suites.registry.Task` with the given physics (defaults: the task's)."""
    physics = {**task.physics, **(physics or {})}
    if task.env == "cartpole":
        return make_cartpole(**physics, max_episode_steps=task.max_episode_steps)
    raise ValueError(f"unknown environment {task.env!r}")
