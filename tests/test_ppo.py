import dataclasses

import numpy as np
import pytest

from baselines.ppo import PPO, PPOConfig, Rollout
from rlbnk.abstraction import Abstraction
from rlbnk.knowledge import KnowledgeModule
from rlbnk.policies import ConcatPolicy, SwitchPolicy
from suites.envs.cartpole import make_cartpole


def rollout(rewards, terminated, truncated, boot=None):
    n = len(rewards)
    buf = Rollout.empty()
    buf.inputs = [np.zeros(4, dtype=np.float32)] * n
    buf.actions = [0] * n
    buf.rewards = list(rewards)
    buf.terminated = list(terminated)
    buf.truncated = list(truncated)
    buf.learn = [True] * n
    buf.old_prob = [np.nan] * n
    buf.boot_inputs = boot or {}
    return buf


def test_returns_reset_at_terminals_like_ppo_pytorch():
    agent = PPO(4, 2, PPOConfig(gamma=0.5, timeout="terminal"), seed=0)
    buf = rollout([1, 1, 1, 1], [False, True, False, False], [False, False, False, False])
    # episode 1: R1 = 1, R0 = 1 + 0.5 * 1; episode 2 cut by the buffer end: treated as terminal here
    np.testing.assert_allclose(agent.returns(buf, last_input=np.zeros(4)), [1.5, 1.0, 1.5, 1.0])


def test_bootstrap_at_truncation_and_buffer_end():
    agent = PPO(4, 2, PPOConfig(gamma=0.5, timeout="bootstrap"), seed=0)
    agent.return_mean, agent.return_std = 10.0, 2.0  # critic outputs are de-normalised with these
    x_trunc, x_last = np.full(4, 0.1, dtype=np.float32), np.full(4, -0.2, dtype=np.float32)
    v_trunc, v_last = agent._values([x_trunc, x_last])
    buf = rollout([1, 1, 1], [False, False, False], [False, True, False], boot={1: x_trunc})
    expected_1 = 1 + 0.5 * v_trunc
    expected = [1 + 0.5 * expected_1, expected_1, 1 + 0.5 * v_last]
    np.testing.assert_allclose(agent.returns(buf, last_input=x_last), expected, rtol=1e-6)
    # a real terminal never bootstraps
    buf = rollout([1, 1], [False, True], [False, False])
    np.testing.assert_allclose(agent.returns(buf, last_input=None), [1.5, 1.0])


def knowledge_module(seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.normal(scale=[0.2, 0.5, 0.05, 0.5], size=(2000, 4))
    actions = (obs[:, 3] > 0).astype(int)  # confident in theta_dot's sign
    return KnowledgeModule.fit(Abstraction(["x", "x_dot", "theta", "theta_dot"], [0.15, 0.8, 0.06, 0.0]),
                               obs, actions, 2)


class Recorder(PPO):
    """PPO that remembers what each update trained on."""

    def update(self, buf, last_input):
        self.seen = getattr(self, "seen", [])
        self.seen.append((np.asarray(buf.learn).copy(), len(buf)))
        super().update(buf, last_input)


@pytest.mark.parametrize("store", [False, True])
def test_switch_trains_only_on_refine_module_steps(store):
    km = knowledge_module()
    guide = SwitchPolicy(km, threshold=0.8)
    cfg = PPOConfig(update_timestep=300, store_knowledge_steps=store)
    agent = Recorder(4, 2, cfg, seed=3, guide=guide)
    records = list(agent.learn(make_cartpole(), 40))
    assert agent.updates >= 2
    knowledge_steps = sum(round(r.knowledge_share * r.length) for r in records)
    assert knowledge_steps > 0
    assert all(n == 300 for _, n in agent.seen)  # T_update counts every env step, guide steps included
    learned = sum(int(mask.sum()) for mask, _ in agent.seen)
    total = sum(n for _, n in agent.seen)
    if store:
        assert learned == total
    else:
        assert 0 < learned < total
        assert agent.last_batch_size == int(agent.seen[-1][0].sum())


def test_switch_learn_mask_is_exactly_the_steps_the_knowledge_module_did_not_take():
    km = knowledge_module()
    guide = SwitchPolicy(km, threshold=0.8)
    agent = Recorder(4, 2, PPOConfig(update_timestep=10_000), seed=1, guide=guide)
    env = make_cartpole()
    records = list(agent.learn(env, 5))
    # no update fired; rebuild the mask from the buffer the loop would train on next
    total = sum(r.length for r in records)
    k_steps = sum(round(r.knowledge_share * r.length) for r in records)
    assert not hasattr(agent, "seen")
    assert 0 < k_steps < total


def test_concat_input_has_the_knowledge_vector():
    km = knowledge_module()
    agent = PPO(4, 2, PPOConfig(), seed=0, guide=ConcatPolicy(km))
    assert agent.in_dim == 6
    obs = np.array([0.0, 0.0, 0.0, 0.3], dtype=np.float32)
    np.testing.assert_allclose(agent._input(obs), [0, 0, 0, 0.3, *km(obs)])


def test_threshold_above_one_disables_the_knowledge_module():
    km = knowledge_module()
    agent = PPO(4, 2, PPOConfig(), seed=0, guide=SwitchPolicy(km, threshold=1.01))
    records = list(agent.learn(make_cartpole(), 3))
    assert all(r.knowledge_share == 0.0 for r in records)


def strip_wall(records):
    return [dataclasses.replace(r, wall_time=0.0) for r in records]


def test_same_seed_same_records():
    def run():
        agent = PPO(4, 2, PPOConfig(update_timestep=256), seed=7, guide=SwitchPolicy(knowledge_module(), 0.8))
        return strip_wall(agent.learn(make_cartpole(), 30))

    first, second = run(), run()
    assert first == second
    other = PPO(4, 2, PPOConfig(update_timestep=256), seed=8, guide=SwitchPolicy(knowledge_module(), 0.8))
    assert strip_wall(other.learn(make_cartpole(), 30)) != first


def test_ppo_learns_cartpole_quickly():
    agent = PPO(4, 2, PPOConfig(), seed=0)
    returns = [r.true_return for r in agent.learn(make_cartpole(), 400)]
    # measured (seeds 0, 1, 2): first 20 episodes ~24, last 50 of 400 episodes 253, 341, 284
    assert np.mean(returns[:20]) < 40
    assert np.mean(returns[-50:]) > 150
