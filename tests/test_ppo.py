import dataclasses

import numpy as np
import pytest
import torch

from rlbnk_baselines.ppo import PPO, ActorCritic, PPOConfig, Rollout, discounted_returns
from rlbnk.abstraction import Abstraction
from rlbnk.knowledge import KnowledgeModule
from rlbnk.policies import ConcatPolicy, SwitchPolicy
from suites.envs.cartpole import make_cartpole
from suites.envs.vector import VectorCartPole, VectorSparseReward


def test_returns_reset_at_terminals_like_ppo_pytorch():
    # episode 1: R1 = 1, R0 = 1 + 0.5 * 1; episode 2 cut by the buffer end: terminal without a bootstrap
    ends = np.array([False, True, False, True])
    np.testing.assert_allclose(discounted_returns(np.ones(4), ends, np.zeros(4), 0.5), [1.5, 1.0, 1.5, 1.0])


def one_seed_rollout(rewards, terminated, truncated):
    n = len(rewards)
    buf = Rollout(1, n, 4)
    buf.n = n
    buf.rewards[0] = rewards
    buf.terminated[0] = terminated
    buf.ends[0] = np.asarray(terminated) | np.asarray(truncated)
    buf.learn[0] = True
    return buf


def test_bootstrap_at_truncation_and_buffer_end():
    agent = PPO(4, 2, PPOConfig(gamma=0.5, timeout="bootstrap"), seeds=[0])
    agent.return_mean[0], agent.return_std[0] = 10.0, 2.0  # critic outputs are de-normalised with these
    x_trunc, x_last = np.full(4, 0.1, dtype=np.float32), np.full(4, -0.2, dtype=np.float32)
    v_trunc, v_last = agent.values(0, np.stack([x_trunc, x_last]))
    buf = one_seed_rollout([1, 1, 1], [False, False, False], [False, True, False])
    buf.boot_inputs[0, 1] = x_trunc
    expected_1 = 1 + 0.5 * v_trunc
    expected = [1 + 0.5 * expected_1, expected_1, 1 + 0.5 * v_last]
    np.testing.assert_allclose(agent.returns(0, buf, last_input=x_last), expected, rtol=1e-6)
    # a real terminal never bootstraps
    buf = one_seed_rollout([1, 1], [False, True], [False, False])
    np.testing.assert_allclose(agent.returns(0, buf, last_input=None), [1.5, 1.0])
    # and "terminal" mode never does
    faithful = PPO(4, 2, PPOConfig(gamma=0.5, timeout="terminal"), seeds=[0])
    buf = one_seed_rollout([1, 1, 1], [False, False, False], [False, True, False])
    np.testing.assert_allclose(faithful.returns(0, buf, last_input=x_last), [1.5, 1.0, 1.0])


def test_update_matches_torch_autograd_and_adam():
    """One numpy update (K = 1) equals PPO-PyTorch's loss, autograd and torch.optim.Adam, with guide
    probabilities and unlearned steps in the rollout."""
    cfg = PPOConfig(k_epochs=1, update_timestep=50)
    agent = PPO(4, 2, cfg, seeds=[5])
    rng = np.random.default_rng(0)
    T = 50
    buf = Rollout(1, T, 4)
    buf.n = T
    buf.inputs[:] = rng.normal(size=(1, T, 4))
    buf.actions[:] = rng.integers(0, 2, (1, T))
    buf.rewards[:] = rng.random((1, T))
    buf.ends[0, [10, 30]] = buf.terminated[0, 10] = True
    buf.learn[:] = rng.random((1, T)) > 0.3
    buf.old_prob[0, :5], buf.learn[0, :5] = 0.9, True  # steps the guide took, trained on (authors' variant)
    torch.manual_seed(5)
    net = ActorCritic(4, 2, 64)
    assert np.array_equal(agent.layout.row(net), agent.theta[0])  # same initial weights as PPO-PyTorch
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, betas=(cfg.beta1, cfg.beta2))
    learn = buf.learn[0]
    returns = agent.returns(0, buf, np.zeros(4, dtype=np.float32))[learn]
    target = torch.tensor((returns - returns.mean()) / (returns.std(ddof=1) + 1e-5), dtype=torch.float32)
    x, a = torch.tensor(buf.inputs[0][learn]), torch.tensor(buf.actions[0][learn])
    guide_prob = torch.tensor(buf.old_prob[0][learn], dtype=torch.float32)
    with torch.no_grad():
        old = torch.log_softmax(net.actor(x), -1).gather(1, a[:, None]).squeeze(1)
        old = torch.where(torch.isnan(guide_prob), old, torch.log(guide_prob))
    logp_all = torch.log_softmax(net.actor(x), -1)
    logp = logp_all.gather(1, a[:, None]).squeeze(1)
    entropy = -(logp_all.exp() * logp_all).sum(-1)
    values = net.critic(x).squeeze(-1)
    ratio = torch.exp(logp - old)
    adv = target - values.detach()
    surrogate = torch.min(ratio * adv, torch.clamp(ratio, 0.8, 1.2) * adv)
    loss = (-surrogate + 0.5 * torch.nn.functional.mse_loss(values, target) - 0.01 * entropy).mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    before = agent.theta[0].copy()
    agent.update(buf, np.array([0]), np.zeros((1, 4), dtype=np.float32), np.array([False]))
    step = np.abs(agent.layout.row(net) - before).max()
    assert step > 1e-3  # Adam's first step moves weights by ~lr
    np.testing.assert_allclose(agent.theta[0], agent.layout.row(net), atol=1e-6)
    assert agent.updates[0] == 1 and agent.last_batch_size[0] == learn.sum()


def knowledge_module(seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.normal(scale=[0.2, 0.5, 0.05, 0.5], size=(2000, 4))
    actions = (obs[:, 3] > 0).astype(int)  # confident in theta_dot's sign
    return KnowledgeModule.fit(Abstraction(["x", "x_dot", "theta", "theta_dot"], [0.15, 0.8, 0.06, 0.0]),
                               obs, actions, 2)


class Recorder(PPO):
    """PPO that remembers what each update trained on."""

    def update(self, buf, idx, last_inputs, done):
        self.seen = getattr(self, "seen", [])
        self.seen += [(buf.learn[i, : buf.n].copy(), buf.n) for i in idx]
        super().update(buf, idx, last_inputs, done)


def records_of(agent, venv, episodes):
    out = {s: [] for s in agent.seeds}
    for i, r in agent.learn(venv, episodes):
        out[agent.seeds[i]].append(dataclasses.replace(r, wall_time=0.0))
    return out


@pytest.mark.parametrize("store", [False, True])
def test_switch_trains_only_on_refine_module_steps(store):
    guide = SwitchPolicy(knowledge_module(), threshold=0.8)
    cfg = PPOConfig(update_timestep=300, store_knowledge_steps=store)
    agent = Recorder(4, 2, cfg, seeds=[3], guide=guide)
    records = records_of(agent, make_cartpole(), 40)[3]
    assert agent.updates[0] >= 2
    knowledge_steps = sum(round(r.knowledge_share * r.length) for r in records)
    assert knowledge_steps > 0
    assert all(n == 300 for _, n in agent.seen)  # T_update counts every env step, guide steps included
    learned = sum(int(mask.sum()) for mask, _ in agent.seen)
    total = sum(n for _, n in agent.seen)
    if store:
        assert learned == total
    else:
        assert 0 < learned < total
        assert agent.last_batch_size[0] == int(agent.seen[-1][0].sum())


def test_concat_input_has_the_knowledge_vector():
    km = knowledge_module()
    agent = PPO(4, 2, PPOConfig(), seeds=[0], guide=ConcatPolicy(km))
    assert agent.in_dim == 6
    obs = np.array([[0.0, 0.0, 0.0, 0.3]], dtype=np.float32)
    np.testing.assert_allclose(agent.inputs(obs)[0], [0, 0, 0, 0.3, *km(obs[0])])


def test_threshold_above_one_disables_the_knowledge_module():
    agent = PPO(4, 2, PPOConfig(), seeds=[0], guide=SwitchPolicy(knowledge_module(), threshold=1.01))
    assert all(r.knowledge_share == 0.0 for r in records_of(agent, make_cartpole(), 3)[0])


def test_same_seed_same_records_other_seed_other_records():
    def run(seed):
        agent = PPO(4, 2, PPOConfig(update_timestep=256), seeds=[seed], guide=SwitchPolicy(knowledge_module(), 0.8))
        return records_of(agent, make_cartpole(), 30)[seed]

    assert run(7) == run(7)
    assert run(8) != run(7)


GUIDES = {
    "ppo": lambda: None,
    "switch": lambda: SwitchPolicy(knowledge_module(), 0.8),
    "concat": lambda: ConcatPolicy(knowledge_module()),
}


@pytest.mark.parametrize("store", [False, True])
@pytest.mark.parametrize("guide", sorted(GUIDES))
def test_a_seeds_records_do_not_depend_on_its_block(guide, store):
    """Seed 3 alone, in {0, 1, 2, 3} and in {3, 7, 8, 9}: the same records, bit for bit, although the
    other seeds finish at other times (so the updates batch different numbers of seeds)."""
    if store and guide != "switch":
        pytest.skip("store_knowledge_steps only matters with the switch guide")
    cfg = PPOConfig(update_timestep=128, store_knowledge_steps=store)

    def run(seeds, sparse=False):
        venv = VectorCartPole(len(seeds))
        if sparse:
            venv = VectorSparseReward(venv, 25)
        return records_of(PPO(4, 2, cfg, seeds=seeds, guide=GUIDES[guide]()), venv, 40)[3]

    alone, first, second = run([3]), run([0, 1, 2, 3]), run([3, 7, 8, 9])
    assert len(alone) == 40 and sum(r.length for r in alone) > 4 * 128  # several updates happened
    assert first == alone and second == alone
    assert run([3, 7], sparse=True) == run([0, 3], sparse=True)


def test_finetune_block_continues_each_seeds_own_state():
    """PPO-finetune: each seed's pre-trained state goes on in the target MDP, whatever its block."""
    def pretrain(seeds):
        agent = PPO(4, 2, PPOConfig(update_timestep=128), seeds=seeds)
        records_of(agent, VectorCartPole(len(seeds)), 20)
        return dict(zip(seeds, agent.state_dict()))

    states = pretrain([3, 5])
    assert states[3]["adam_t"] > 0 and states[3]["updates"] > 0
    assert np.array_equal(pretrain([3])[3]["theta"], states[3]["theta"])

    def finetune(seeds):
        agent = PPO(4, 2, PPOConfig(update_timestep=128), seeds=seeds)
        agent.load_state_dict([states[s] for s in seeds])
        return records_of(agent, VectorCartPole(len(seeds), pole_length=2.0), 20)[3]

    assert finetune([3]) == finetune([5, 3])
    with pytest.raises(ValueError, match="states for"):
        PPO(4, 2, seeds=[0, 1]).load_state_dict([states[3]])


def test_a_finished_seed_stops_and_the_others_go_on():
    agent = PPO(4, 2, PPOConfig(update_timestep=200), seeds=[0, 1])
    venv = VectorCartPole(2)
    stepped = np.zeros(2, dtype=np.int64)
    original = venv.step

    def step(actions, active=None):
        stepped[:] += active
        return original(actions, active)

    venv.step = step
    episodes = [0, 0]
    for i, r in agent.learn(venv, 5):
        episodes[i] += 1
        assert episodes[i] <= 5
        assert r.env_steps == stepped[i]  # a seed's env steps are its own environment's
    assert episodes == [5, 5]


def test_greedy_policy_of_a_seed_is_that_seeds_actor():
    agent = PPO(4, 2, PPOConfig(), seeds=[0, 1])
    obs = np.random.default_rng(0).normal(size=(64, 4)).astype(np.float32)
    for i in range(2):
        actor = agent.policy(i).actor
        np.testing.assert_array_equal(agent.policy(i).act_batch(obs), np.argmax(actor(obs), axis=1))
    assert not np.array_equal(agent.policy(0).act_batch(obs), agent.policy(1).act_batch(obs))


def test_ppo_learns_cartpole_quickly():
    agent = PPO(4, 2, PPOConfig(), seeds=[0, 1])
    runs = records_of(agent, VectorCartPole(2), 400)
    for returns in ([r.true_return for r in rs] for rs in runs.values()):
        # measured (seeds 0, 1): first 20 episodes ~20-25, last 50 of 400 episodes > 250
        assert np.mean(returns[:20]) < 40
        assert np.mean(returns[-50:]) > 150


def test_a_stored_knowledge_steps_ratio_is_pi_over_q_or_over_e_to_the_q_as_the_authors_store_it():
    """One hand-made step where the network acted with confidence Q = 0.9 and the actor gives that
    action pi = 0.6, beside one where the actor acted (its own log-probability kept): the ratio the
    clipped loss sees is pi / Q = 0.667 with log Q stored, and pi / e^Q = 0.244 with Q stored raw, as
    in the authors' script; there (ratio < 1 - eps) the clipped loss has a gradient only where the
    advantage is positive."""
    from rlbnk_baselines.ppo import old_log_prob

    logp = np.log(np.array([0.6, 0.3], dtype=np.float32))
    guide = np.array([0.9, np.nan])
    ratio = lambda mode: np.exp(logp - old_log_prob(logp, guide, mode))  # noqa: E731
    assert ratio("log") == pytest.approx([0.6 / 0.9, 1.0], rel=1e-6)
    assert ratio("raw") == pytest.approx([0.6 / np.exp(0.9), 1.0], rel=1e-6)
    r = ratio("raw")[0]
    for advantage, moves in ((1.0, True), (-1.0, False)):  # PPO's min(r A, clip(r, 0.8, 1.2) A)
        chosen = min(r * advantage, float(np.clip(r, 0.8, 1.2)) * advantage)
        assert (chosen == r * advantage) == moves  # the unclipped term (it carries the gradient) or the constant
    with pytest.raises(ValueError, match="knowledge_logprob"):
        PPOConfig(knowledge_logprob="ln")
