"""Gymnasium CartPole-v1 with settable physics (the generalization setting's source and target MDPs).

The settable parameters are CARL's contextual CartPole's: pole length, cart mass, pole mass,
gravity, force magnitude and time step. Their defaults are gymnasium's, so a task that sets none of
them is CartPole-v1 bit for bit.
"""

from __future__ import annotations

import math

import gymnasium as gym

from suites.envs.kind import EnvKind

DEFAULT_POLE_LENGTH = 1.0  # full length in metres; gymnasium stores half of it as `length`
DEFAULT_CART_MASS = 1.0  # kg
# name -> (gymnasium's default, unit): the physics a task, a setting or the CLI may set
PHYSICS = {
    "pole_length": (DEFAULT_POLE_LENGTH, "m, full length"),
    "cart_mass": (DEFAULT_CART_MASS, "kg"),
    "pole_mass": (0.1, "kg"),
    "gravity": (9.8, "m/s^2"),
    "force_mag": (10.0, "N, the push of either action"),
    "tau": (0.02, "s, the Euler time step"),
}


def check_physics(physics: dict) -> dict:
    """``physics`` with every value a positive finite float, or a ``ValueError`` naming the field."""
    unknown = sorted(set(physics) - set(PHYSICS))
    if unknown:
        raise ValueError(f"CartPole physics {unknown[0]!r} is unknown; allowed: {', '.join(PHYSICS)}")
    out = {}
    for name, value in physics.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ValueError(f"CartPole physics {name!r} must be a positive finite number ({PHYSICS[name][1]}), "
                             f"got {value!r}")
        out[name] = float(value)
    return out


def make_cartpole(max_episode_steps: int = 500, render_mode: str | None = None, **physics) -> gym.Env:
    """CartPole-v1 with the given physics (:data:`PHYSICS`; the rest gymnasium's defaults)."""
    env = gym.make("CartPole-v1", max_episode_steps=max_episode_steps, render_mode=render_mode)
    set_physics(env.unwrapped, **physics)
    return env


def set_physics(core, **physics) -> None:
    """Set the physics of an unwrapped CartPole (single or numpy-vectorised: same attributes).

    Gymnasium caches ``total_mass`` and ``polemass_length`` in ``__init__``; they are recomputed here.
    """
    values = {name: default for name, (default, _) in PHYSICS.items()} | check_physics(physics)
    core.length = values["pole_length"] / 2.0
    core.masscart = values["cart_mass"]
    core.masspole = values["pole_mass"]
    core.gravity = values["gravity"]
    core.force_mag = values["force_mag"]
    core.tau = values["tau"]
    core.total_mass = core.masspole + core.masscart
    core.polemass_length = core.masspole * core.length


def _make(task, physics: dict) -> gym.Env:
    return make_cartpole(**physics, max_episode_steps=task.max_episode_steps)


def _frame_rate(physics: dict) -> float:
    return 1.0 / physics.get("tau", PHYSICS["tau"][0])  # real time: one frame per Euler step


#: CartPole: settable physics, a numpy-vectorised form, 1 a step up to the step limit, the batched
#: noise evaluation, the "3 theta + theta_dot" controller and a trainable PPO expert (suites/experts).
ENV = EnvKind(make=_make, physics=PHYSICS, vector="suites.envs.vector:vector_cartpole",
              return_cap_is_step_limit=True, noise=True,
              controllers={"controller": "suites.experts:cartpole_controller"}, ppo_expert=True,
              frame_rate=_frame_rate)
