"""Environments of the suite: CartPole variants, the PLE games (Catcher, FlappyBird), and setting wrappers.

A task's environment is an *env kind*: one module here (``suites/envs/cartpole.py``, ``catcher.py``,
``flappybird.py``) or a user's module, each defining ``ENV = EnvKind(...)`` (:mod:`suites.envs.kind`);
``env_kind(task.env)`` finds it. ``make_env(task, physics)`` is the one factory the runner and the
artifacts use.
"""

from __future__ import annotations

import gymnasium as gym

from suites.envs.kind import EnvKind, UnknownEnvError, builtin_envs, env_kind

__all__ = ["EnvKind", "UnknownEnvError", "builtin_envs", "env_kind", "make_env"]


def make_env(task, physics: dict | None = None) -> gym.Env:
    """The environment of a :class:`suites.definition.registry.Task` with the given physics (defaults: the task's)."""
    physics = {**task.physics, **(physics or {})}
    return env_kind(task.env).make(task, physics)
