"""Gymnasium CartPole-v1 with settable physics (the generalization setting's source and target MDPs)."""

from __future__ import annotations

import gymnasium as gym

DEFAULT_POLE_LENGTH = 1.0  # full length in metres; gymnasium stores half of it as `length`
DEFAULT_CART_MASS = 1.0  # kg


def make_cartpole(pole_length: float = DEFAULT_POLE_LENGTH, cart_mass: float = DEFAULT_CART_MASS,
                  max_episode_steps: int = 500, render_mode: str | None = None) -> gym.Env:
    """CartPole-v1 whose pole has full length ``pole_length`` (m) and cart mass ``cart_mass`` (kg).

    Only those two parameters change; gymnasium caches ``total_mass`` and ``polemass_length`` in
    ``__init__``, so they are recomputed here.
    """
    env = gym.make("CartPole-v1", max_episode_steps=max_episode_steps, render_mode=render_mode)
    set_physics(env.unwrapped, pole_length, cart_mass)
    return env


def set_physics(core, pole_length: float = DEFAULT_POLE_LENGTH, cart_mass: float = DEFAULT_CART_MASS) -> None:
    """Set the physics of an unwrapped CartPole (single or numpy-vectorised: same attributes)."""
    if not pole_length > 0 or not cart_mass > 0:
        raise ValueError(f"pole_length and cart_mass must be positive, got {pole_length}, {cart_mass}")
    core.length = pole_length / 2.0
    core.masscart = cart_mass
    core.total_mass = core.masspole + core.masscart
    core.polemass_length = core.masspole * core.length
