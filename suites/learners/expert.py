"""The expert that produced the demonstrations, evaluated as it acted (its random actions included)."""

from __future__ import annotations

import numpy as np

from suites.learners import Block, Learner, Run


class Rows:
    """Fixed policies as one batched act over the block's rows: row i acts with ``policies[i]``."""

    def __init__(self, policies: list):
        self.policies = policies

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.array([int(policy(o)) for policy, o in zip(self.policies, obs)])


def records(block: Block) -> Run:
    from rlbnk_baselines.expert import evaluate
    from suites.experts import load_expert
    from suites.experts.noisy import NoisyExpert

    setting, task = block.spec["setting"], block.task
    policy, _ = load_expert(task.env, setting.get("expert") or task.expert)
    epsilon = setting.get("expert_epsilon", 0.0)
    policies = [NoisyExpert(policy, task.n_actions, epsilon, s) if epsilon else policy for s in block.eval_seeds]
    episodes = block.spec["method"]["eval_episodes"]
    return Run("eval", episodes, evaluate(Rows(policies), block.env, episodes, block.eval_seeds), None)


LEARNER = Learner(records, saves_policy=False)
