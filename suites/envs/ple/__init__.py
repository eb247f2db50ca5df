"""Headless, pure-numpy reimplementations of two PyGame Learning Environment games.

Importing this package registers the Gymnasium ids

* ``"PLE-Catcher-v0"``    -> :class:`Catcher`    (``Discrete(3)``: 0 left, 1 right, 2 no-op)
* ``"PLE-FlappyBird-v0"`` -> :class:`FlappyBird` (``Discrete(2)``: 0 flap, 1 no-op)

Both follow real PLE exactly by default (spec ``docs/ple-games.md``); keyword arguments
of ``gymnasium.make`` go to the class constructors. No step limit is added by the
registration: the classes truncate themselves after ``max_steps`` steps.
"""

from __future__ import annotations

import gymnasium as gym

from suites.envs.ple._game import FPS
from suites.envs.ple._rect import DEFAULT_REWARDS, round_half_away
from suites.envs.ple.catcher import Catcher
from suites.envs.ple.flappybird import FlappyBird

__all__ = [
    "DEFAULT_REWARDS",
    "ENV_IDS",
    "Catcher",
    "FlappyBird",
    "make_game",
    "register_envs",
    "round_half_away",
]

#: Gymnasium id -> entry point.
ENV_IDS = {
    "PLE-Catcher-v0": "suites.envs.ple.catcher:Catcher",
    "PLE-FlappyBird-v0": "suites.envs.ple.flappybird:FlappyBird",
}


def make_game(game: type, task, physics: dict) -> gym.Env:
    """A task's game (an env kind's ``make``: suites/envs/catcher.py, suites/envs/flappybird.py)."""
    if physics:
        raise ValueError(f"task {task.name!r}: the PLE games take no physics, got {physics}")
    # The PLE classes truncate themselves after max_steps (truncated=True, like TimeLimit).
    return game(max_steps=task.max_episode_steps, **task.env_kwargs)


def frame_rate(physics: dict) -> float:
    """Real-time playback: PLE's frame rate."""
    return FPS


def register_envs() -> None:
    """Register the PLE ids with Gymnasium; ids already registered are left alone."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


register_envs()
