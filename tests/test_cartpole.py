import math

import gymnasium as gym
import numpy as np
import pytest

from suites.envs import env_kind
from suites.envs.cartpole import PHYSICS, make_cartpole
from suites.store.runs import PHYSICS_COLUMNS
from suites.envs.vector import VectorCartPole

PARAMS = ["gravity", "masscart", "masspole", "total_mass", "length", "polemass_length", "force_mag", "tau"]


def physics(env):
    return {k: getattr(env.unwrapped, k) for k in PARAMS}


def test_defaults_equal_gymnasium():
    assert physics(make_cartpole()) == physics(gym.make("CartPole-v1"))


@pytest.mark.parametrize("kwargs,changed", [
    ({"pole_length": 3.0}, {"length": 1.5, "polemass_length": 0.15}),
    ({"cart_mass": 10.0}, {"masscart": 10.0, "total_mass": 10.1}),
])
def test_variants_change_exactly_the_named_parameters(kwargs, changed):
    base, variant = physics(make_cartpole()), physics(make_cartpole(**kwargs))
    diff = {k for k in PARAMS if base[k] != variant[k]}
    assert diff == set(changed)
    for k, v in changed.items():
        assert variant[k] == pytest.approx(v)


def test_longer_pole_changes_the_dynamics():
    a, b = make_cartpole(), make_cartpole(pole_length=3.0)
    oa, _ = a.reset(seed=0)
    ob, _ = b.reset(seed=0)
    assert (oa == ob).all()
    assert not (a.step(1)[0] == b.step(1)[0]).all()


def test_step_limit_and_bad_physics():
    env = make_cartpole(max_episode_steps=7)
    env.reset(seed=0)
    truncated = False
    for _ in range(7):
        _, _, terminated, truncated, _ = env.step(_ % 2)
    assert truncated and not terminated
    with pytest.raises(ValueError):
        make_cartpole(pole_length=0)


def reference_step(state, action, pole_length=1.0, cart_mass=1.0, pole_mass=0.1, gravity=9.8, force_mag=10.0,
                   tau=0.02):
    """Gymnasium's CartPole equations of motion (Florian 2007, semi-implicit in gymnasium's order, Euler)
    written out from the physical parameters, independent of the code under test."""
    x, x_dot, theta, theta_dot = state
    half = pole_length / 2
    total = cart_mass + pole_mass
    force = force_mag if action == 1 else -force_mag
    temp = (force + pole_mass * half * theta_dot**2 * math.sin(theta)) / total
    theta_acc = (gravity * math.sin(theta) - math.cos(theta) * temp) / (
        half * (4.0 / 3.0 - pole_mass * math.cos(theta) ** 2 / total))
    x_acc = temp - pole_mass * half * theta_acc * math.cos(theta) / total
    return np.array([x + tau * x_dot, x_dot + tau * x_acc, theta + tau * theta_dot, theta_dot + tau * theta_acc])


VARIANTS = {"pole_length": 3.0, "cart_mass": 10.0, "pole_mass": 0.5, "gravity": 24.8, "force_mag": 4.0, "tau": 0.05}


def test_the_settable_physics_are_the_registrys():
    assert set(PHYSICS) == set(VARIANTS) and env_kind("cartpole").physics is PHYSICS
    assert list(PHYSICS) == PHYSICS_COLUMNS


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_each_parameter_follows_the_equations_of_motion(name):
    physics = {name: VARIANTS[name]}
    single = make_cartpole(**physics)
    vector = VectorCartPole(2, **physics)
    obs, _ = single.reset(seed=3)
    vec_obs = vector.reset([3, 4])
    state = single.unwrapped.state.copy()
    assert (vec_obs[0] == obs).all()
    for t, action in enumerate([1, 1, 0, 1, 0, 0]):
        expected = reference_step(state, action, **physics)
        obs, *_ = single.step(action)
        vec_obs, *_ = vector.step(np.array([action, 1 - action]))
        assert np.allclose(single.unwrapped.state, expected, rtol=1e-12, atol=1e-12), (name, t)
        assert (vector.state[0] == np.asarray(single.unwrapped.state)).all()  # the same bits as gymnasium's step
        state = expected
    default = reference_step(np.array([0.01, 0.2, 0.03, -0.1]), 1)
    assert not np.allclose(reference_step(np.array([0.01, 0.2, 0.03, -0.1]), 1, **physics), default)  # it matters


@pytest.mark.parametrize("value", [0, -1.0, math.inf, math.nan, "heavy", True])
def test_bad_physics_is_a_clear_error(value):
    with pytest.raises(ValueError, match="'gravity' must be a positive finite number"):
        make_cartpole(gravity=value)
    with pytest.raises(ValueError, match="'gravity' must be a positive finite number"):
        VectorCartPole(1, gravity=value)
    with pytest.raises(ValueError, match="'wind' is unknown; allowed: pole_length, cart_mass"):
        make_cartpole(wind=1.0)
