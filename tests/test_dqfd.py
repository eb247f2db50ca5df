"""DQfD: loss pieces on hand-made numbers, replay bookkeeping, the numpy update against torch, learning."""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from baselines.dqfd import DQfD, DQfDConfig, double_q_target, margin_loss
from baselines.mlp import mlp
from baselines.replay import NStepAccumulator, PrioritizedReplay, Transition, demo_transitions, importance_weights


# ----------------------------------------------------------------- helpers
def fake_demos(n: int, obs_dim: int = 4, episode_len: int = 7, seed: int = 0):
    """Consecutive 'episodes' of random transitions; every episode ends in a truncation, the last one too."""
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((n, obs_dim)).astype(np.float32)
    truncated = (np.arange(n) % episode_len) == episode_len - 1
    truncated[-1] = True
    return SimpleNamespace(
        obs=obs, actions=rng.integers(0, 2, n).astype(np.int64), rewards=np.ones(n, np.float32),
        next_obs=(obs + 0.1).astype(np.float32), terminated=np.zeros(n, bool), truncated=truncated, meta={},
    )


def agent_transition(rng, obs_dim: int = 4, value: float | None = None) -> Transition:
    obs = rng.standard_normal(obs_dim).astype(np.float32) if value is None else np.full(obs_dim, value, np.float32)
    action = 0 if rng is None else int(rng.integers(2))
    return Transition(obs, action, 1.0, obs + 1, 0.99, 3.0, obs + 2, 0.97)


def greedy_returns(agent, episodes: int, seed: int) -> list[float]:
    from suites.envs.cartpole import make_cartpole

    env = make_cartpole()
    out = []
    obs, _ = env.reset(seed=seed)
    for e in range(episodes):
        if e:
            obs, _ = env.reset()
        ret, done = 0.0, False
        while not done:
            obs, r, terminated, truncated, _ = env.step(agent.act(obs))
            ret += r
            done = terminated or truncated
        out.append(ret)
    return out


# ----------------------------------------------------------------- large-margin loss
def test_margin_loss_zero_when_expert_dominates_by_the_margin():
    q = np.array([[2.0, 1.2], [0.0, -0.9], [-1.0, 5.0]])  # gaps 0.8 (exactly the margin), 0.9, 6.0
    assert np.allclose(margin_loss(q, np.array([0, 0, 1]), 0.8), 0.0)
    q3 = np.array([[3.0, 1.0, 2.2]])
    assert np.allclose(margin_loss(q3, np.array([0]), 0.8), 0.0)


def test_margin_loss_hand_computed():
    q = np.array([[1.0, 0.5, 0.3], [0.1, 0.5, 0.2], [2.0, 1.5, 0.0]])
    a_e = np.array([1, 1, 0])
    # row 0: max(1.8, 0.5, 1.1) - 0.5 = 1.3; row 1: max(0.9, 0.5, 1.0) - 0.5 = 0.5; row 2: max(2.0, 2.3, 0.8) - 2.0 = 0.3
    assert np.allclose(margin_loss(q, a_e, 0.8), [1.3, 0.5, 0.3])
    assert np.allclose(margin_loss(np.array([[0.0, 0.0]]), np.array([0]), 0.8), [0.8])


# ----------------------------------------------------------------- n-step returns
def push_all(acc, rewards, terminated, truncated):
    out = []
    for i, r in enumerate(rewards):
        obs = np.array([float(i)])
        out += acc.push(obs, 0, r, obs + 1, terminated[i], truncated[i])
    return out


def test_n_step_return_without_episode_end():
    acc = NStepAccumulator(3, 0.9)
    out = push_all(acc, [1, 2, 3, 4], [False] * 4, [False] * 4)
    assert len(out) == 2  # steps 0 and 1 have their 3 following rewards; 2 and 3 are pending
    assert out[0].n_return == pytest.approx(1 + 0.9 * 2 + 0.81 * 3)  # 5.23
    assert out[0].n_disc == pytest.approx(0.729)
    assert out[0].n_obs[0] == 3.0  # next_obs of step 2: the state s_{t+3}
    assert out[1].n_return == pytest.approx(2 + 0.9 * 3 + 0.81 * 4)  # 7.94
    assert out[1].n_obs[0] == 4.0
    assert out[0].disc1 == pytest.approx(0.9) and out[0].reward == 1.0 and out[0].next_obs[0] == 1.0
    rest = acc.flush()  # data that stops: bootstrap from where it stopped
    assert [t.n_return for t in rest] == pytest.approx([3 + 0.9 * 4, 4])
    assert [t.n_disc for t in rest] == pytest.approx([0.81, 0.9])
    assert all(t.n_obs[0] == 4.0 for t in rest)


def test_n_step_return_with_terminal_inside_window():
    acc = NStepAccumulator(3, 0.9)
    out = push_all(acc, [1, 2, 3, 4], [False, False, True, False], [False] * 4)
    # the episode ends at step 2 (a real terminal): no bootstrap for any of its steps
    assert len(out) == 3
    assert [t.n_return for t in out] == pytest.approx([1 + 1.8 + 2.43, 2 + 2.7, 3])
    assert [t.n_disc for t in out] == [0.0, 0.0, 0.0]
    assert [t.disc1 for t in out] == pytest.approx([0.9, 0.9, 0.0])
    assert len(acc.pending) == 1  # step 3 starts a new episode


def test_n_step_return_with_truncation():
    acc = NStepAccumulator(3, 0.9)
    out = push_all(acc, [1, 2, 3, 4], [False] * 4, [False, True, False, False])
    # time limit at step 1: bootstrap from the state the episode was cut in (next_obs of step 1)
    assert [t.n_return for t in out] == pytest.approx([1 + 1.8, 2])
    assert [t.n_disc for t in out] == pytest.approx([0.81, 0.9])
    assert [t.n_obs[0] for t in out] == [2.0, 2.0]
    assert [t.disc1 for t in out] == pytest.approx([0.9, 0.9])  # truncation is not a terminal
    both = push_all(NStepAccumulator(3, 0.9), [1, 2], [False, True], [False, True])
    assert [t.n_disc for t in both] == [0.0, 0.0]  # terminated and truncated together: a terminal


def test_demo_transitions_follow_episode_boundaries():
    demos = SimpleNamespace(
        obs=np.arange(6, dtype=np.float32)[:, None], actions=np.zeros(6, np.int64),
        rewards=np.array([1, 2, 3, 4, 5, 6], np.float32), next_obs=np.arange(1, 7, dtype=np.float32)[:, None],
        terminated=np.array([0, 0, 1, 0, 0, 0], bool), truncated=np.array([0, 0, 0, 0, 0, 1], bool),
    )
    rows = demo_transitions(demos, 2, 0.5)
    assert [t.obs[0] for t in rows] == [0, 1, 2, 3, 4, 5]  # every demonstration, in order
    assert [t.n_return for t in rows] == pytest.approx([1 + 1, 2 + 1.5, 3, 4 + 2.5, 5 + 3, 6])
    assert [t.n_disc for t in rows] == pytest.approx([0.25, 0, 0, 0.25, 0.25, 0.5])


# ----------------------------------------------------------------- double-Q target
def test_double_q_target_hand_made():
    q_online = np.array([[1.0, 3.0], [5.0, 2.0]])
    q_target = np.array([[10.0, 20.0], [30.0, 40.0]])
    y = double_q_target(q_online, q_target, np.array([1.0, 1.0]), np.array([0.9, 0.5]))
    # the online net picks action 1 then 0; the target net evaluates them (plain max would give 19, 21)
    assert y == pytest.approx([1 + 0.9 * 20, 1 + 0.5 * 30])


def test_learner_uses_online_argmax_and_target_value():
    agent = DQfD(4, 2, DQfDConfig(lambda_n=0.0, lambda_e=0.0, gamma=0.9), seed=0, demos=fake_demos(10))
    for p in (agent.params[4], agent.target_params[4]):
        p[:] = 0.0  # W3 = 0: Q(s, .) = b3 in every state
    agent.params[5][:] = [3.0, 1.0]  # online prefers action 0 everywhere
    agent.target_params[5][:] = [10.0, 20.0]  # the target values action 0 at 10 (its own max is 20)
    idx = np.arange(10)
    batch = agent.replay.batch(idx)
    _, td = agent.loss_and_grad(batch, np.ones(10))
    q_sa = np.where(batch.action == 0, 3.0, 1.0)
    y1 = batch.reward + batch.disc1 * 10.0
    assert td == pytest.approx(np.abs(q_sa - y1), abs=1e-5)
    assert np.all(batch.disc1 == pytest.approx(0.9))


# ----------------------------------------------------------------- prioritized replay
def test_priorities_updated_after_a_learning_step_with_demo_and_agent_bonus():
    cfg = DQfDConfig(batch_size=64, buffer_size=100)
    agent = DQfD(4, 2, cfg, seed=1, demos=fake_demos(20))
    rng = np.random.default_rng(0)
    for _ in range(60):
        agent.replay.add(agent_transition(rng))
    before = agent.replay.priority.copy()
    net_before = copy.deepcopy(agent.q_net)
    target_before = agent.target_theta.copy()
    info = agent.train_step()
    idx, td = info["idx"], info["td_abs"]
    demo = idx < 20
    assert demo.any() and (~demo).any()
    expected = td + np.where(demo, 1.0, 0.001)
    assert agent.replay.priority[idx] == pytest.approx(expected, rel=1e-6)
    untouched = np.setdiff1d(np.arange(80), idx)
    assert np.array_equal(agent.replay.priority[untouched], before[untouched])  # still the initial max priority
    assert np.all(agent.replay.priority[idx] != before[idx])
    # the |TD| used is the 1-step double-Q error of the network before the update, recomputed in torch
    batch = agent.replay.batch(idx)
    tgt = mlp(4, 2)
    torch.nn.utils.vector_to_parameters(torch.from_numpy(target_before), tgt.parameters())
    with torch.no_grad():
        s, s1 = torch.from_numpy(batch.obs.copy()), torch.from_numpy(batch.next_obs.copy())
        a_star = net_before(s1).argmax(1, keepdim=True)
        y1 = torch.from_numpy(batch.reward) + torch.from_numpy(batch.disc1) * tgt(s1).gather(1, a_star).squeeze(1)
        q_sa = net_before(s).gather(1, torch.from_numpy(batch.action)[:, None]).squeeze(1)
    assert td == pytest.approx((q_sa - y1).abs().numpy(), rel=1e-4, abs=1e-5)
    # sampling follows the new priorities: p**alpha / sum
    p = agent.replay.priority[:80] ** cfg.alpha
    assert agent.replay.probabilities(np.arange(80)) == pytest.approx(p / p.sum())


def test_demonstrations_never_evicted():
    demos = fake_demos(5)
    rows = demo_transitions(demos, 3, 0.99)
    replay = PrioritizedReplay(4, rows, agent_capacity=7, alpha=0.4, eps_a=0.001, eps_d=1.0, block=4)
    demo_table = replay.table[:5].copy()
    for k in range(100):  # the agent part overflows ~14 times
        replay.add(agent_transition(None, value=float(k)))
        replay.update_priorities(np.array([0, 5 + (k % 7)]), np.array([0.5, 0.1]))
    assert np.array_equal(replay.table[:5], demo_table)
    assert len(replay) == 12 and replay.agent_size == 7 and replay.agent_added == 100
    assert sorted(replay.table[5:, 0]) == list(range(93, 100))  # the 7 most recent agent transitions
    assert np.all(replay.table[:5, replay.col["is_demo"]] == 1) and np.all(replay.table[5:, replay.col["is_demo"]] == 0)
    rng = np.random.default_rng(0)
    drawn = np.concatenate([replay.sample(16, 0.6, rng)[0] for _ in range(50)])
    assert set(drawn) == set(range(12))


def test_demonstrations_never_evicted_during_learning(cartpole_demos):
    from suites.envs.cartpole import make_cartpole

    demos = SimpleNamespace(**{k: getattr(cartpole_demos, k)[:300] for k in
                               ("obs", "actions", "rewards", "next_obs", "terminated", "truncated")})
    demos.truncated = demos.truncated.copy()
    demos.truncated[-1] = True
    agent = DQfD(4, 2, DQfDConfig(buffer_size=40, pretrain_steps=20, epsilon=0.5), seed=0, demos=demos)
    table = agent.replay.table[:300].copy()
    records = list(agent.learn(make_cartpole(), 8))
    assert records[-1].env_steps > 5 * 40
    assert np.array_equal(agent.replay.table[:300], table)
    assert agent.replay.agent_size == 40 and len(agent.replay) == 340


def test_importance_weights_for_known_priorities():
    replay = PrioritizedReplay(1, [], agent_capacity=4, alpha=0.5, eps_a=0.001, eps_d=1.0, block=2)
    for k in range(4):
        replay.add(Transition(np.array([k], np.float32), 0, 0.0, np.zeros(1), 0.9, 0.0, np.zeros(1), 0.0))
    replay.update_priorities(np.arange(4), np.array([1.0, 4.0, 9.0, 16.0]) - 0.001)  # p = 1, 4, 9, 16
    probs = np.array([1.0, 2.0, 3.0, 4.0]) / 10.0  # p**0.5 / sum
    assert replay.probabilities(np.arange(4)) == pytest.approx(probs)
    w_all = (4 * probs) ** -0.6
    assert importance_weights(probs, 4, 0.6) == pytest.approx(w_all / w_all.max())
    rng = np.random.default_rng(0)
    counts = np.zeros(4)
    for _ in range(200):
        idx, w = replay.sample(50, 0.6, rng)
        counts += np.bincount(idx, minlength=4)
        raw = (4 * probs[idx]) ** -0.6
        assert w == pytest.approx(raw / raw.max())
    assert counts / counts.sum() == pytest.approx(probs, abs=0.01)
    idx, w = replay.sample(50, 1.0, rng)  # batch of 50 always holds row 0 here (stratified draws)
    assert 0 in idx and w[idx == 0] == pytest.approx(1.0) and w[idx == 3] == pytest.approx(0.25)


def test_sampling_skips_empty_rows_and_large_buffer_frequencies():
    replay = PrioritizedReplay(1, [], agent_capacity=1000, alpha=1.0, eps_a=0.001, eps_d=1.0, block=32)
    for k in range(70):  # rows 70..999 stay empty
        replay.add(Transition(np.array([k], np.float32), 0, 0.0, np.zeros(1), 0.9, 0.0, np.zeros(1), 0.0))
    replay.update_priorities(np.arange(70), np.arange(70) + 1.0 - 0.001)
    rng = np.random.default_rng(1)
    idx = np.concatenate([replay.sample(64, 0.6, rng)[0] for _ in range(500)])
    assert idx.max() < 70
    freq = np.bincount(idx, minlength=70) / len(idx)
    assert freq == pytest.approx((np.arange(70) + 1) / np.sum(np.arange(70) + 1), abs=0.004)


# ----------------------------------------------------------------- the numpy update against torch
def torch_dqfd_loss(net, target, batch, weights, cfg: DQfDConfig):
    """The DQfD loss written directly in torch (autograd does the gradient)."""
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a))
    s, s1, sn = t(batch.obs), t(batch.next_obs), t(batch.n_obs)
    a = t(batch.action)
    q = net(s)
    q_sa = q.gather(1, a[:, None]).squeeze(1)
    with torch.no_grad():
        y1 = t(batch.reward) + t(batch.disc1) * target(s1).gather(1, net(s1).argmax(1, keepdim=True)).squeeze(1)
        yn = t(batch.n_return) + t(batch.n_disc) * target(sn).gather(1, net(sn).argmax(1, keepdim=True)).squeeze(1)
    huber = lambda x, y: torch.nn.functional.huber_loss(x, y, reduction="none", delta=cfg.huber_delta)
    margins = torch.full_like(q, cfg.margin)
    margins.scatter_(1, a[:, None], 0.0)
    j_e = (q + margins).max(1).values - q_sa
    per = huber(q_sa, y1) + cfg.lambda_n * huber(q_sa, yn) + cfg.lambda_e * t(batch.is_demo).float() * j_e
    l2 = sum((m.weight ** 2).sum() for m in net if isinstance(m, torch.nn.Linear))
    return (t(weights).float() * per).mean() + cfg.lambda_l2 * l2


@pytest.mark.parametrize("lambda_l2", [1e-5, 0.1])
def test_numpy_gradient_matches_torch_autograd(lambda_l2):
    cfg = DQfDConfig(batch_size=48, lambda_l2=lambda_l2, n_step=3)
    agent = DQfD(4, 3, cfg, seed=2, demos=replace_actions(fake_demos(30), 3))
    rng = np.random.default_rng(5)
    for _ in range(40):
        t = agent_transition(rng)
        agent.replay.add(t._replace(disc1=0.0 if rng.random() < 0.2 else 0.99, reward=float(rng.normal())))
    agent.target_theta[:] = agent.theta + 0.3 * rng.standard_normal(agent.theta.shape).astype(np.float32)
    agent.theta *= 3.0  # larger Q spread so that Huber's linear part and the margin both matter
    idx, w = agent.replay.sample(cfg.batch_size, 0.7, agent.rng)
    batch = agent.replay.batch(idx)
    assert batch.is_demo.any() and (~batch.is_demo).any()
    loss, _ = agent.loss_and_grad(batch, w)
    net = copy.deepcopy(agent.q_net)
    target = mlp(4, 3)
    torch.nn.utils.vector_to_parameters(torch.from_numpy(agent.target_theta.copy()), target.parameters())
    t_loss = torch_dqfd_loss(net, target, batch, w, cfg)
    t_loss.backward()
    t_grad = torch.cat([p.grad.reshape(-1) for p in net.parameters()]).numpy()
    assert loss == pytest.approx(float(t_loss.detach()), rel=1e-5)
    assert np.allclose(agent.grad, t_grad, rtol=1e-4, atol=1e-6)
    assert np.abs(t_grad).max() > 1e-3


def replace_actions(demos, n_actions):
    demos.actions = np.random.default_rng(3).integers(0, n_actions, len(demos.actions)).astype(np.int64)
    return demos


def test_adam_step_matches_torch_adam():
    cfg = DQfDConfig(lr=3e-3)
    agent = DQfD(4, 2, cfg, seed=0, demos=fake_demos(10))
    ref = torch.nn.Parameter(torch.from_numpy(agent.theta.copy()))
    opt = torch.optim.Adam([ref], lr=cfg.lr, eps=cfg.adam_eps)
    rng = np.random.default_rng(0)
    for _ in range(5):
        g = rng.standard_normal(agent.theta.shape).astype(np.float32)
        agent.grad[:] = g
        agent.adam_step()
        ref.grad = torch.from_numpy(g.copy())
        opt.step()
    assert np.allclose(agent.theta, ref.detach().numpy(), rtol=1e-5, atol=1e-7)


def test_module_shares_the_trained_parameters():
    agent = DQfD(4, 2, DQfDConfig(pretrain_steps=5), seed=0, demos=fake_demos(20))
    agent.pretrain()
    x = np.random.default_rng(0).standard_normal((8, 4)).astype(np.float32)
    with torch.no_grad():
        q_torch = agent.q_net(torch.from_numpy(x)).numpy()
    assert np.allclose(agent.q_values(x), q_torch, atol=1e-5)
    state = agent.state_dict()
    other = DQfD(4, 2, DQfDConfig(), seed=9, demos=fake_demos(20))
    other.load_state_dict(state)
    assert np.array_equal(other.act_batch(x), agent.act_batch(x))
    assert np.allclose(other.q_values(x), agent.q_values(x))


# ----------------------------------------------------------------- whole runs on CartPole
def short_run(demos, seed):
    from suites.envs.cartpole import make_cartpole

    agent = DQfD(4, 2, DQfDConfig(pretrain_steps=300, epsilon=0.3), seed=seed, demos=demos)
    return [r.as_dict() | {"wall_time": None} for r in agent.learn(make_cartpole(), 6)], agent


def test_same_seed_same_records(cartpole_demos):
    a, agent_a = short_run(cartpole_demos, 3)
    b, agent_b = short_run(cartpole_demos, 3)
    assert a == b
    assert np.array_equal(agent_a.theta, agent_b.theta)
    c, _ = short_run(cartpole_demos, 4)
    assert c != a


def test_pretraining_then_short_run_learns(cartpole_demos):
    # observed (seeds 0-9): after 800 pre-training updates the mean greedy return over 3 episodes is
    # 274-479 (median ~390; 468 for seed 0); a random policy scores ~22. The bar is far below that.
    from suites.envs.cartpole import make_cartpole

    agent = DQfD(4, 2, DQfDConfig(pretrain_steps=800), seed=0, demos=cartpole_demos)
    assert np.mean(greedy_returns(agent, 3, seed=123)) < 100  # the untrained net does not balance
    agent.pretrain()
    assert np.mean(greedy_returns(agent, 3, seed=123)) > 150
    records = list(agent.learn(make_cartpole(), 3, seed=7))
    assert np.mean([r.true_return for r in records]) > 150
    assert records[-1].env_steps == sum(r.length for r in records)
    assert all(r.knowledge_share == 0.0 and r.agent_return == r.true_return for r in records)


def test_runs_without_demonstrations():
    from suites.envs.cartpole import make_cartpole

    agent = DQfD(4, 2, DQfDConfig(buffer_size=500), seed=0, demos=None)
    records = list(agent.learn(make_cartpole(), 4))
    assert agent.replay.n_demo == 0 and agent.replay.agent_added == records[-1].env_steps
    assert agent.updates > 0 and agent.updates <= records[-1].env_steps
