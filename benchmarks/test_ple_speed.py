"""Single-environment step speed of the headless PLE games (pytest-benchmark).

Run: ``python -m pytest benchmarks/test_ple_speed.py`` (not part of the default test
run). Each round does ``N_STEPS`` steps with preseeded random actions, resetting
whenever an episode ends; ``extra_info["steps_per_s"]`` gives the rate from the
mean round time and ``extra_info["steps_per_s_best"]`` from the fastest round.
For reference, real PLE (pygame, headless) does about 68,000 steps/s for Catcher
and 9,500 for FlappyBird on the development machine. No timing is asserted.
"""

from __future__ import annotations

import random

import gymnasium as gym
import pytest

from suites.envs.ple import Catcher, FlappyBird

N_STEPS = 10_000


def _actions(n_actions, seed=0):
    """Uniformly random action indices, as Python ints."""
    rng = random.Random(seed)
    return [rng.randrange(n_actions) for _ in range(N_STEPS)]


def _run(env, actions):
    step, reset = env.step, env.reset
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()


def _bench(benchmark, env, actions):
    env.reset(seed=0)
    benchmark.pedantic(_run, args=(env, actions), rounds=15, iterations=1, warmup_rounds=1)
    stats = benchmark.stats.stats
    benchmark.extra_info["steps_per_s"] = round(N_STEPS / stats.mean)
    benchmark.extra_info["steps_per_s_best"] = round(N_STEPS / stats.min)


@pytest.mark.parametrize("wrapped", [False, True], ids=["unwrapped", "gym.make"])
def test_catcher_steps_per_second(benchmark, wrapped):
    env = gym.make("PLE-Catcher-v0") if wrapped else Catcher()
    _bench(benchmark, env, _actions(3))


@pytest.mark.parametrize("wrapped", [False, True], ids=["unwrapped", "gym.make"])
def test_flappybird_steps_per_second(benchmark, wrapped):
    env = gym.make("PLE-FlappyBird-v0") if wrapped else FlappyBird()
    _bench(benchmark, env, _actions(2))
