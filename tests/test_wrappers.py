import gymnasium as gym
import numpy as np
import pytest

from suites.envs.wrappers import NoisyObservation, SparseReward, uniform_noise


class Scripted(gym.Env):
    """Gives a scripted reward sequence, then terminates (or truncates)."""

    observation_space = gym.spaces.Box(-1, 1, (2,))
    action_space = gym.spaces.Discrete(2)

    def __init__(self, rewards, truncate=False):
        self.rewards, self.truncate = list(rewards), truncate

    def reset(self, seed=None, options=None):
        self.t = 0
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        r = self.rewards[self.t]
        self.t += 1
        end = self.t == len(self.rewards)
        return np.full(2, self.t, dtype=np.float32), r, end and not self.truncate, end and self.truncate, {}


def given(rewards, T, flush=False, truncate=False, episodes=1):
    env = SparseReward(Scripted(rewards, truncate), T, flush)
    out = []
    for _ in range(episodes):
        env.reset()
        done = False
        while not done:
            _, r, term, trunc, info = env.step(0)
            out.append((r, info["true_reward"]))
            done = term or trunc
    return out


def test_sum_of_last_T_rewards_at_multiples_of_T_only():
    rewards = [1, 2, 3, 4, 5, 6, 7]
    seen = [r for r, _ in given(rewards, 3)]
    assert seen == [0, 0, 6, 0, 0, 15, 0]  # the last partial window (7) is dropped
    assert [t for _, t in given(rewards, 3)] == rewards  # the true reward is kept for the records


def test_flush_delivers_the_partial_window_once():
    seen = [r for r, _ in given([1, 2, 3, 4, 5, 6, 7], 3, flush=True)]
    assert seen == [0, 0, 6, 0, 0, 15, 7]
    assert sum(seen) == 28  # every reward delivered exactly once: no double counting


def test_flush_on_a_multiple_of_T_does_not_double_count():
    seen = [r for r, _ in given([1, 1, 1, 1, 1, 1], 3, flush=True)]
    assert seen == [0, 0, 3, 0, 0, 3]


def test_window_restarts_every_episode_and_on_truncation():
    seen = [r for r, _ in given([1, 1, 1, 1, 1], 2, truncate=True, episodes=2)]
    assert seen == [0, 2, 0, 2, 0] * 2  # the 5th reward of episode 1 never leaks into episode 2


def test_T1_is_the_dense_reward_and_bad_T_is_refused():
    assert [r for r, _ in given([3, 1, 4], 1)] == [3, 1, 4]
    with pytest.raises(ValueError):
        SparseReward(Scripted([1]), 0)


def test_noise_is_bounded_independent_and_seeded():
    rng = np.random.default_rng(0)
    z = uniform_noise(rng, 0.3, (200_000, 4))
    assert np.abs(z).max() <= 0.3
    assert z.min() < -0.299 and z.max() > 0.299  # it fills the ball, not a smaller one
    np.testing.assert_allclose(z.mean(axis=0), 0, atol=3e-3)
    np.testing.assert_allclose(z.var(axis=0), 0.3 ** 2 / 3, rtol=0.02)  # uniform variance
    corr = np.corrcoef(z.T)
    np.testing.assert_allclose(corr[np.triu_indices(4, 1)], 0, atol=0.01)  # components independent
    a = uniform_noise(np.random.default_rng(5), 0.1, (10, 4))
    b = uniform_noise(np.random.default_rng(5), 0.1, (10, 4))
    np.testing.assert_array_equal(a, b)


def test_noisy_observation_wrapper_adds_noise_to_what_the_agent_sees():
    env = NoisyObservation(gym.make("CartPole-v1"), 0.2, seed=3)
    clean = gym.make("CartPole-v1")
    o1, _ = env.reset(seed=0)
    o2, _ = clean.reset(seed=0)
    assert np.abs(o1 - o2).max() <= 0.2 + 1e-6 and not np.array_equal(o1, o2)


def test_batched_noise_evaluation_matches_its_contract():
    from suites.execution.evaluation import make_vector_cartpole, noisy_returns

    envs = make_vector_cartpole(16, {}, 50)
    right = lambda obs: np.ones(len(obs), dtype=np.int64)  # noqa: E731 - always push right: falls quickly
    r1, l1 = noisy_returns(right, envs, 0.1, seed=0)
    r2, _ = noisy_returns(right, envs, 0.1, seed=0)
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(r1, l1)  # CartPole: reward 1 per step
    assert (l1 >= 1).all() and (l1 < 50).all()
    balance = lambda obs: (3 * obs[:, 2] + obs[:, 3] > 0).astype(np.int64)  # noqa: E731
    r3, _ = noisy_returns(balance, envs, 0.0, seed=0)
    assert (r3 == 50).all()  # the step limit of the vector env is respected


def test_sparsify_matches_the_wrapper_on_stored_episodes():
    from suites.envs.wrappers import sparsify

    rewards = np.array([1, 2, 3, 4, 5, 6, 7, 1, 1, 1], dtype=float)
    ends = np.zeros(10, dtype=bool)
    ends[[6, 9]] = True  # two episodes: 7 steps, 3 steps
    np.testing.assert_array_equal(sparsify(rewards, ends, 3), [0, 0, 6, 0, 0, 15, 0, 0, 0, 3])
    live = [r for r, _ in given([1, 2, 3, 4, 5, 6, 7], 3)] + [r for r, _ in given([1, 1, 1], 3)]
    np.testing.assert_array_equal(sparsify(rewards, ends, 3), live)
    np.testing.assert_array_equal(sparsify(rewards, ends, 3, flush=True)[[6, 9]], [7, 3])
