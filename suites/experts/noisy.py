"""A weaker demonstrator: the expert, but acting at random with some probability."""

from __future__ import annotations

import numpy as np


class NoisyExpert:
    """The expert, but with probability ``epsilon`` a uniformly random action (the one recorded): a
    weaker demonstrator with the same state distribution early on. Its draws come from ``seed``."""

    def __init__(self, policy, n_actions: int, epsilon: float, seed: int):
        self.policy, self.n_actions, self.epsilon = policy, n_actions, epsilon
        self.rng = np.random.default_rng([seed, 7])  # 7: this stream only, apart from the env's seed

    def __call__(self, obs: np.ndarray) -> int:
        explore, action = self.rng.random(), int(self.rng.integers(self.n_actions))
        return action if explore < self.epsilon else int(self.policy(obs))
