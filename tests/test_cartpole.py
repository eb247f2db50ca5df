import gymnasium as gym
import pytest

from suites.envs.cartpole import make_cartpole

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
