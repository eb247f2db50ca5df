"""Environments of the suite: CartPole variants, the PLE games (Catcher, FlappyBird), and setting wrappers.

``make_env(task, physics)`` is the one factory the runner and the artifacts use.
"""

from __future__ import annotations

import gymnasium as gym

from suites.envs.cartpole import make_cartpole


def make_env(task, physics: dict | None = None) -> gym.Env:
    """The environment of a :class:`suites.definition.registry.Task` with the given physics (defaults: the task's)."""
    physics = {**task.physics, **(physics or {})}
    if task.env == "cartpole":
        return make_cartpole(**physics, max_episode_steps=task.max_episode_steps)
    if task.env in ("catcher", "flappybird"):
        from suites.envs.ple import Catcher, FlappyBird

        if physics:
            raise ValueError(f"task {task.name!r}: the PLE games take no physics, got {physics}")
        game = Catcher if task.env == "catcher" else FlappyBird
        # The PLE classes truncate themselves after max_steps (truncated=True, like TimeLimit).
        return game(max_steps=task.max_episode_steps, **task.env_kwargs)
    raise ValueError(f"unknown environment {task.env!r}")
