"""The vector environments of seed-batched training equal the single environments, row by row."""

import numpy as np
import pytest

from rlbnk_baselines.vector_env import EnvList, as_vector
from suites.definition.registry import load_tasks
from suites.envs import make_env
from suites.envs.cartpole import make_cartpole
from suites.envs.vector import ROW_STEP_MAX, VectorCartPole, VectorSparseReward, make_vector_env
from suites.envs.wrappers import SparseReward


def lockstep(venv, singles, seeds, steps, rng, pause=None):
    """Step a vector env and its rows' single envs with the same random actions; rows in ``pause``
    sit out the first half (inactive). Every step's outputs must be equal, row for row."""
    obs = venv.reset(seeds)
    single_obs = [env.reset(seed=s)[0] for env, s in zip(singles, seeds)]
    n = len(seeds)
    for t in range(steps):
        active = np.ones(n, dtype=bool)
        if pause is not None and t < steps // 2:
            active[pause] = False
        actions = rng.integers(0, 2, n)
        obs, reward, terminated, truncated, true = venv.step(actions, active)
        for i in np.flatnonzero(active):
            o, r, te, tr, info = singles[i].step(int(actions[i]))
            assert np.array_equal(obs[i], o) and reward[i] == r and terminated[i] == te and truncated[i] == tr
            assert true[i] == info.get("true_reward", r)
            single_obs[i] = o
        for i in np.flatnonzero(~active):
            assert reward[i] == 0 and not terminated[i] and not truncated[i]
            assert np.array_equal(obs[i], single_obs[i])  # an inactive row keeps its state
        done = terminated | truncated
        if done.any():
            obs = venv.reset_done(done)
            for i in np.flatnonzero(done):
                single_obs[i] = singles[i].reset()[0]
                assert np.array_equal(obs[i], single_obs[i])


@pytest.mark.parametrize("physics", [{}, {"pole_length": 3.0}, {"cart_mass": 10.0}])
@pytest.mark.parametrize("rows", [3, ROW_STEP_MAX + 4])  # the row-by-row step and the array step
def test_vector_cartpole_equals_gymnasium_row_by_row(physics, rows):
    seeds = [0, 3, 11] + list(range(100, 100 + rows - 3))
    venv = VectorCartPole(rows, **physics, max_episode_steps=60)
    lockstep(venv, [make_cartpole(**physics, max_episode_steps=60) for _ in seeds], seeds, 2000 if rows == 3 else 400,
             np.random.default_rng(0), pause=[1])


def test_vector_sparse_reward_equals_the_single_wrapper():
    seeds = [5, 6]
    venv = VectorSparseReward(VectorCartPole(2, max_episode_steps=80), 25, flush=True)
    singles = [SparseReward(make_cartpole(max_episode_steps=80), 25, flush=True) for _ in seeds]
    lockstep(venv, singles, seeds, 1500, np.random.default_rng(1), pause=[0])


@pytest.mark.parametrize("game", ["catcher", "flappybird"])
def test_ple_games_as_a_list(game):
    task = load_tasks()[game]
    seeds = [1, 2]
    venv = make_vector_env(task, 2)
    assert isinstance(venv, EnvList)
    lockstep(venv, [make_env(task) for _ in seeds], seeds, 600, np.random.default_rng(2), pause=[1])


def test_bad_arguments():
    with pytest.raises(ValueError, match="seeds for"):
        VectorCartPole(2).reset([0])
    with pytest.raises(ValueError, match="positive"):
        VectorCartPole(2, pole_length=-1.0)
    with pytest.raises(ValueError, match="T must be"):
        VectorSparseReward(VectorCartPole(1), 0)
    single = make_cartpole()
    assert as_vector(single).num_envs == 1
    venv = VectorCartPole(2)
    assert as_vector(venv) is venv
