"""DQfD: loss pieces on hand-made numbers, replay bookkeeping, both backends' update against torch and
the compiled one against the numpy one, learning, and the seed block (each seed's run independent of
the seeds that share its block)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from rlbnk_baselines.configs import DQFD_BACKENDS
from rlbnk_baselines.dqfd import DQfD, DQfDConfig, double_q_target, margin_loss, stacked_forward
from rlbnk_baselines.mlp import mlp
from rlbnk_baselines.replay import (NStepAccumulator, NStepBuffer, PrioritizedReplay, Transition, demo_transitions,
                              importance_weights, transition_rows)
from suites.envs.vector import VectorCartPole

ONE = np.array([0])  # the seed index of a one-seed replay


@pytest.fixture(params=DQFD_BACKENDS)
def backend(request) -> str:
    """Each backend of the update in turn (the tests that hold for both)."""
    return request.param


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


def add(replay, transitions, seed: int = 0) -> None:
    """Agent transitions into one seed's replay, in order."""
    replay.add(np.full(len(transitions), seed), transition_rows(transitions, replay.obs_dim))


def seed_batch(batch, k: int):
    """Seed k's part of a stacked batch, as (B, ...) arrays."""
    return SimpleNamespace(**{f: getattr(batch, f)[k] for f in ("obs", "next_obs", "n_obs", "action", "reward",
                                                                  "disc1", "n_return", "n_disc", "is_demo")})


def greedy_returns(policy, episodes: int, seed: int) -> list[float]:
    from suites.envs.cartpole import make_cartpole

    env = make_cartpole()
    out = []
    obs, _ = env.reset(seed=seed)
    for e in range(episodes):
        if e:
            obs, _ = env.reset()
        ret, done = 0.0, False
        while not done:
            obs, r, terminated, truncated, _ = env.step(policy.act(obs))
            ret += r
            done = terminated or truncated
        out.append(ret)
    return out


def run_block(demos, seeds, episodes=3, **cfg):
    """Records per seed value (wall_time blanked) and the agent, after a short run on VectorCartPole
    (``backend`` in ``cfg``, else the default)."""
    agent = DQfD(4, 2, DQfDConfig(**{"pretrain_steps": 60, "epsilon": 0.3, **cfg}), seeds=seeds, demos=demos)
    records: dict[int, list[dict]] = {s: [] for s in seeds}
    for i, rec in agent.learn(VectorCartPole(len(seeds)), episodes):
        records[seeds[i]].append(rec.as_dict() | {"wall_time": None})
    return records, agent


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


@pytest.mark.parametrize("n", [1, 3, 10])
def test_batched_n_step_buffer_is_the_accumulator_per_seed(n):
    """Three seeds with random rewards, terminals and truncations, a varying subset pushing at each
    step: every seed's rows are its own NStepAccumulator's transitions, bit for bit, in order."""
    rng = np.random.default_rng(n)
    n_seeds, d, gamma = 3, 2, 0.97
    buf = NStepBuffer(n_seeds, n, gamma, d)
    refs = [NStepAccumulator(n, gamma) for _ in range(n_seeds)]
    got, want = [[] for _ in range(n_seeds)], [[] for _ in range(n_seeds)]
    for step in range(300):
        sid = np.flatnonzero(rng.random(n_seeds) < 0.7)
        if not len(sid):
            continue
        obs = rng.standard_normal((len(sid), d)).astype(np.float32)
        nxt = rng.standard_normal((len(sid), d)).astype(np.float32)
        act, rew = rng.integers(0, 2, len(sid)), rng.normal(size=len(sid))
        term, trunc = rng.random(len(sid)) < 0.05, rng.random(len(sid)) < 0.05
        seeds, rows = buf.push(sid, obs, act, rew, nxt, term, trunc)
        assert np.all(np.diff(seeds) >= 0)  # grouped by seed
        for s, row in zip(seeds, rows):
            got[s].append(row)
        for k, s in enumerate(sid):
            want[s] += refs[s].push(obs[k], act[k], rew[k], nxt[k], term[k], trunc[k])
    for s in range(n_seeds):
        assert len(got[s]) == len(want[s]) > 20
        assert np.array_equal(np.array(got[s]), transition_rows(want[s], d))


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


def test_learner_uses_online_argmax_and_target_value(backend):
    agent = DQfD(4, 2, DQfDConfig(lambda_n=0.0, lambda_e=0.0, gamma=0.9, backend=backend), seeds=[0, 1],
                 demos=fake_demos(10))
    nets = agent.nets
    for m in (nets.mats[2], nets.target_mats[2]):
        m[..., :-1] = 0.0  # W3 = 0: Q(s, .) = b3 in every state
    nets.mats[2][:, :, -1] = [[3.0, 1.0], [1.0, 3.0]]  # seed 0's online net prefers action 0, seed 1's action 1
    nets.target_mats[2][:, :, -1] = [[10.0, 20.0], [10.0, 20.0]]  # the target values action 0 at 10 (its max is 20)
    idx = np.tile(np.arange(10), (2, 1))
    batch = agent.replay.batch(np.arange(2), idx)
    _, td = agent.loss_and_grad(nets, batch, np.ones((2, 10)))
    for k, (q_pref, y_next) in enumerate([((3.0, 1.0), 10.0), ((1.0, 3.0), 20.0)]):
        b = seed_batch(batch, k)
        q_sa = np.where(b.action == 0, *q_pref)
        assert td[k] == pytest.approx(np.abs(q_sa - (b.reward + b.disc1 * y_next)), abs=1e-5)
        assert np.all(b.disc1 == pytest.approx(0.9))


# ----------------------------------------------------------------- prioritized replay
def test_priorities_updated_after_a_learning_step_with_demo_and_agent_bonus(backend):
    cfg = DQfDConfig(batch_size=64, buffer_size=100, backend=backend)
    agent = DQfD(4, 2, cfg, seeds=[1, 2], demos=fake_demos(20))
    rng = np.random.default_rng(0)
    for s in (0, 1):
        add(agent.replay, [agent_transition(rng) for _ in range(60)], seed=s)
    before = agent.replay.priority.copy()
    nets_before = [agent.policy(k).module() for k in (0, 1)]
    target_before = agent.nets.target.copy()
    u = np.stack([r.random(cfg.batch_size) for r in agent.rngs])
    info = agent.train_step(agent.nets, np.arange(2), u, np.full(2, 0.6))
    idx, td = info["idx"], info["td_abs"]
    batch = agent.replay.batch(np.arange(2), idx)
    for k in (0, 1):
        demo = idx[k] < 20
        assert demo.any() and (~demo).any()
        expected = td[k] + np.where(demo, 1.0, 0.001)
        assert agent.replay.priority[k, idx[k]] == pytest.approx(expected, rel=1e-6)
        untouched = np.setdiff1d(np.arange(80), idx[k])
        assert np.array_equal(agent.replay.priority[k, untouched], before[k, untouched])  # the initial max priority
        assert np.all(agent.replay.priority[k, idx[k]] != before[k, idx[k]])
        # the |TD| used is the 1-step double-Q error of the network before the update, recomputed in torch
        b = seed_batch(batch, k)
        tgt = agent.layout.module(target_before[k])
        net = nets_before[k]
        with torch.no_grad():
            s, s1 = torch.from_numpy(b.obs.copy()), torch.from_numpy(b.next_obs.copy())
            a_star = net(s1).argmax(1, keepdim=True)
            y1 = torch.from_numpy(b.reward.copy()) + torch.from_numpy(b.disc1.copy()) * tgt(s1).gather(1, a_star)[:, 0]
            q_sa = net(s).gather(1, torch.from_numpy(b.action)[:, None]).squeeze(1)
        assert td[k] == pytest.approx((q_sa - y1).abs().numpy(), rel=1e-4, abs=1e-5)
        # sampling follows the new priorities: p**alpha / sum
        p = agent.replay.priority[k, :80] ** cfg.alpha
        assert agent.replay.probabilities(k, np.arange(80)) == pytest.approx(p / p.sum())
    assert not np.array_equal(idx[0], idx[1])  # each seed draws from its own generator


def test_demonstrations_never_evicted():
    demos = fake_demos(5)
    rows = demo_transitions(demos, 3, 0.99)
    replay = PrioritizedReplay(1, 4, rows, agent_capacity=7, alpha=0.4, eps_a=0.001, eps_d=1.0, block=4)
    demo_table = replay.table[0, :5].copy()
    for k in range(100):  # the agent part overflows ~14 times
        add(replay, [agent_transition(None, value=float(k))])
        replay.update_priorities(ONE, np.array([[0, 5 + (k % 7)]]), np.array([[0.5, 0.1]]))
    assert np.array_equal(replay.table[0, :5], demo_table)
    assert replay.size()[0] == 12 and replay.agent_size[0] == 7 and replay.agent_added[0] == 100
    assert sorted(replay.table[0, 5:12, 0]) == list(range(93, 100))  # the 7 most recent agent transitions
    assert np.all(replay.table[0, :5, replay.col["is_demo"]] == 1)
    assert np.all(replay.table[0, 5:, replay.col["is_demo"]] == 0)
    rng = np.random.default_rng(0)
    drawn = np.concatenate([replay.sample(ONE, rng.random((1, 16)), [0.6])[0][0] for _ in range(50)])
    assert set(drawn) == set(range(12))


def test_adding_more_rows_than_the_ring_holds_keeps_the_latest():
    replay = PrioritizedReplay(2, 1, [], agent_capacity=3, alpha=1.0, eps_a=0.001, eps_d=1.0, block=2)
    rows = [Transition(np.array([k], np.float32), 0, 0.0, np.zeros(1), 0.9, 0.0, np.zeros(1), 0.0) for k in range(5)]
    replay.add(np.array([0, 0, 0, 0, 0, 1]), transition_rows(rows + rows[:1], 1))
    assert sorted(replay.table[0, :3, 0]) == [2, 3, 4] and replay.agent_pos[0] == 2 and replay.agent_added[0] == 5
    assert replay.table[1, 0, 0] == 0 and replay.agent_size[1] == 1 and replay.agent_added[1] == 1


def test_demonstrations_never_evicted_during_learning(cartpole_demos, backend):
    from suites.envs.cartpole import make_cartpole

    demos = SimpleNamespace(**{k: getattr(cartpole_demos, k)[:300] for k in
                               ("obs", "actions", "rewards", "next_obs", "terminated", "truncated")})
    demos.truncated = demos.truncated.copy()
    demos.truncated[-1] = True
    agent = DQfD(4, 2, DQfDConfig(buffer_size=40, pretrain_steps=20, epsilon=0.5, backend=backend), seeds=[0],
                 demos=demos)
    table = agent.replay.table[0, :300].copy()
    records = [r for _, r in agent.learn(make_cartpole(), 8)]  # one gymnasium env for a one-seed block
    assert records[-1].env_steps > 5 * 40
    assert np.array_equal(agent.replay.table[0, :300], table)
    assert agent.replay.agent_size[0] == 40 and agent.replay.size()[0] == 340


def test_importance_weights_for_known_priorities():
    replay = PrioritizedReplay(1, 1, [], agent_capacity=4, alpha=0.5, eps_a=0.001, eps_d=1.0, block=2)
    add(replay, [Transition(np.array([k], np.float32), 0, 0.0, np.zeros(1), 0.9, 0.0, np.zeros(1), 0.0)
                 for k in range(4)])
    replay.update_priorities(ONE, np.arange(4)[None], np.array([[1.0, 4.0, 9.0, 16.0]]) - 0.001)  # p = 1, 4, 9, 16
    probs = np.array([1.0, 2.0, 3.0, 4.0]) / 10.0  # p**0.5 / sum
    assert replay.probabilities(0, np.arange(4)) == pytest.approx(probs)
    w_all = (4 * probs) ** -0.6
    assert importance_weights(probs, 4, 0.6) == pytest.approx(w_all / w_all.max())
    rng = np.random.default_rng(0)
    counts = np.zeros(4)
    for _ in range(200):
        idx, w = replay.sample(ONE, rng.random((1, 50)), [0.6])
        counts += np.bincount(idx[0], minlength=4)
        raw = (4 * probs[idx[0]]) ** -0.6
        assert w[0] == pytest.approx(raw / raw.max())
    assert counts / counts.sum() == pytest.approx(probs, abs=0.01)
    idx, w = replay.sample(ONE, rng.random((1, 50)), [1.0])  # batch of 50 always holds row 0 here (stratified)
    idx, w = idx[0], w[0]
    assert 0 in idx and w[idx == 0] == pytest.approx(1.0) and w[idx == 3] == pytest.approx(0.25)


def test_sampling_skips_empty_rows_and_large_buffer_frequencies():
    replay = PrioritizedReplay(1, 1, [], agent_capacity=1000, alpha=1.0, eps_a=0.001, eps_d=1.0, block=32)
    add(replay, [Transition(np.array([k], np.float32), 0, 0.0, np.zeros(1), 0.9, 0.0, np.zeros(1), 0.0)
                 for k in range(70)])  # rows 70..999 stay empty
    replay.update_priorities(ONE, np.arange(70)[None], (np.arange(70) + 1.0 - 0.001)[None])
    rng = np.random.default_rng(1)
    idx = np.concatenate([replay.sample(ONE, rng.random((1, 64)), [0.6])[0][0] for _ in range(500)])
    assert idx.max() < 70
    freq = np.bincount(idx, minlength=70) / len(idx)
    assert freq == pytest.approx((np.arange(70) + 1) / np.sum(np.arange(70) + 1), abs=0.004)
    top = replay.sample(ONE, np.nextafter(np.ones((1, 64)), 0.0), [0.6])[0]  # the largest uniforms
    assert top.max() < 70


def test_replays_of_a_block_are_independent():
    """Seed 1's rows, priorities and draws do not move when seed 0's replay changes."""
    rows = demo_transitions(fake_demos(40), 3, 0.99)
    replay = PrioritizedReplay(2, 4, rows, agent_capacity=50, alpha=0.4, eps_a=0.001, eps_d=1.0, block=8)
    rng = np.random.default_rng(0)
    add(replay, [agent_transition(rng) for _ in range(30)], seed=1)
    u = rng.random((2, 16))
    idx1, w1 = replay.sample(np.arange(2), u, [0.6, 0.6])
    add(replay, [agent_transition(rng) for _ in range(30)], seed=0)
    replay.update_priorities(np.array([0]), np.arange(16)[None], rng.random((1, 16)) * 5)
    idx2, w2 = replay.sample(np.arange(2), u, [0.6, 0.6])
    alone = replay.sample(np.array([1]), u[1:], [0.6])
    assert np.array_equal(idx1[1], idx2[1]) and np.array_equal(w1[1], w2[1])
    assert np.array_equal(alone[0][0], idx1[1]) and np.array_equal(alone[1][0], w1[1])
    assert not np.array_equal(idx1[0], idx2[0])


# ----------------------------------------------------------------- the update against torch
def torch_dqfd_loss(net, target, b, weights, cfg: DQfDConfig):
    """The DQfD loss written directly in torch (autograd does the gradient), for one seed's batch."""
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a))
    s, s1, sn = t(b.obs), t(b.next_obs), t(b.n_obs)
    a = t(b.action)
    q = net(s)
    q_sa = q.gather(1, a[:, None]).squeeze(1)
    with torch.no_grad():
        y1 = t(b.reward) + t(b.disc1) * target(s1).gather(1, net(s1).argmax(1, keepdim=True)).squeeze(1)
        yn = t(b.n_return) + t(b.n_disc) * target(sn).gather(1, net(sn).argmax(1, keepdim=True)).squeeze(1)
    huber = lambda x, y: torch.nn.functional.huber_loss(x, y, reduction="none", delta=cfg.huber_delta)
    margins = torch.full_like(q, cfg.margin)
    margins.scatter_(1, a[:, None], 0.0)
    j_e = (q + margins).max(1).values - q_sa
    per = huber(q_sa, y1) + cfg.lambda_n * huber(q_sa, yn) + cfg.lambda_e * t(b.is_demo).float() * j_e
    l2 = sum((m.weight ** 2).sum() for m in net if isinstance(m, torch.nn.Linear))
    return (t(weights).float() * per).mean() + cfg.lambda_l2 * l2


def replace_actions(demos, n_actions):
    demos.actions = np.random.default_rng(3).integers(0, n_actions, len(demos.actions)).astype(np.int64)
    return demos


@pytest.mark.parametrize("lambda_l2", [1e-5, 0.1])
def test_gradient_matches_torch_autograd(lambda_l2, backend):
    """Each seed of a 3-seed block (different networks, batches, weights) against torch autograd."""
    cfg = DQfDConfig(batch_size=48, lambda_l2=lambda_l2, n_step=3, backend=backend)
    agent = DQfD(4, 3, cfg, seeds=[2, 5, 11], demos=replace_actions(fake_demos(30), 3))
    rng = np.random.default_rng(5)
    for s in range(3):
        ts = [agent_transition(rng) for _ in range(40)]
        add(agent.replay, [t._replace(disc1=0.0 if rng.random() < 0.2 else 0.99, reward=float(rng.normal()))
                           for t in ts], seed=s)
    nets = agent.nets
    nets.target[:] = nets.theta + 0.3 * rng.standard_normal(nets.theta.shape).astype(np.float32)
    nets.theta *= 3.0  # larger Q spread so that Huber's linear part and the margin both matter
    sid = np.arange(3)
    idx, w = agent.replay.sample(sid, rng.random((3, cfg.batch_size)), [0.7, 0.8, 0.9])
    batch = agent.replay.batch(sid, idx)
    loss, _ = agent.loss_and_grad(nets, batch, w, with_loss=True)
    for k in range(3):
        b = seed_batch(batch, k)
        assert b.is_demo.any() and (~b.is_demo).any()
        net, target = agent.layout.module(nets.theta[k]), agent.layout.module(nets.target[k])
        t_loss = torch_dqfd_loss(net, target, b, w[k], cfg)
        t_loss.backward()
        t_grad = torch.cat([p.grad.reshape(-1) for p in net.parameters()]).numpy()
        assert loss[k] == pytest.approx(float(t_loss.detach()), rel=1e-5)
        assert np.allclose(agent.layout.to_torch(nets.grad[k]), t_grad, rtol=1e-4, atol=1e-6)
        assert np.abs(t_grad).max() > 1e-3


def test_adam_step_matches_torch_adam(backend):
    """Two seeds, each with its own step count (seed 1 starts two steps behind), against torch.optim.Adam."""
    cfg = DQfDConfig(lr=3e-3, backend=backend)
    agent = DQfD(4, 2, cfg, seeds=[0, 1], demos=fake_demos(10))
    nets = agent.nets
    refs = [torch.nn.Parameter(torch.from_numpy(agent.layout.to_torch(nets.theta[k]))) for k in (0, 1)]
    opts = [torch.optim.Adam([r], lr=cfg.lr, eps=cfg.adam_eps) for r in refs]
    rng = np.random.default_rng(0)
    for step in range(7):
        g = rng.standard_normal(nets.theta.shape).astype(np.float32)
        rows = np.array([0]) if step < 2 else np.arange(2)
        part = nets.take(rows)
        part.grad[:] = g[rows]
        agent.adam_step(part)
        nets.put(rows, part)
        for k in rows:
            refs[k].grad = torch.from_numpy(agent.layout.to_torch(g[k]))
            opts[k].step()
    assert list(nets.adam_t) == [7, 5]
    for k in (0, 1):
        assert np.allclose(agent.layout.to_torch(nets.theta[k]), refs[k].detach().numpy(), rtol=1e-5, atol=1e-7)


def test_initial_networks_are_the_single_seed_ones():
    agent = DQfD(4, 2, DQfDConfig(), seeds=[3, 8], demos=None)
    for k, s in enumerate([3, 8]):
        torch.manual_seed(s)
        ref = torch.nn.utils.parameters_to_vector(mlp(4, 2).parameters()).detach().numpy()
        assert np.array_equal(agent.layout.to_torch(agent.nets.theta[k]), ref)
        assert np.array_equal(agent.nets.target[k], agent.nets.theta[k])


def test_policies_and_state_dict_round_trip(backend):
    agent = DQfD(4, 2, DQfDConfig(pretrain_steps=5, backend=backend), seeds=[0, 1, 2], demos=fake_demos(20))
    agent.pretrain()
    x = np.random.default_rng(0).standard_normal((8, 4)).astype(np.float32)
    states = agent.state_dict()
    assert len(states) == 3 and all(st["pretrained"] and st["adam_t"] == 5 for st in states)
    for k in range(3):
        net = mlp(4, 2)
        net.load_state_dict(states[k]["q_net"])  # an ordinary torch Q-network
        with torch.no_grad():
            q_torch = net(torch.from_numpy(x)).numpy()
        policy = agent.policy(k)
        assert np.allclose(policy.q_values(x), q_torch, atol=1e-5)
        assert np.array_equal(policy.act_batch(x), np.argmax(policy.q_values(x), axis=1))
        assert policy.act(x[0]) == policy.act_batch(x)[0]
    obs = x[:3]
    assert [agent.policy(k).act(obs[k]) for k in range(3)] == list(agent.act_batch(obs))
    other = DQfD(4, 2, DQfDConfig(backend=backend), seeds=[7, 8, 9], demos=fake_demos(20))
    other.load_state_dict(states)
    assert np.array_equal(other.nets.theta, agent.nets.theta) and np.array_equal(other.nets.target, agent.nets.target)
    assert np.array_equal(other.nets.adam_v, agent.nets.adam_v) and list(other.nets.adam_t) == [5, 5, 5]
    assert all(np.array_equal(other.act_batch(x[k: k + 3]), agent.act_batch(x[k: k + 3])) for k in range(5))
    with pytest.raises(ValueError):
        other.load_state_dict(states[:2])


# ----------------------------------------------------------------- whole runs on CartPole
def test_same_seed_same_records(cartpole_demos, backend):
    a, agent_a = run_block(cartpole_demos, [3], backend=backend)
    b, agent_b = run_block(cartpole_demos, [3], backend=backend)
    assert a == b
    assert np.array_equal(agent_a.nets.theta, agent_b.nets.theta)
    c, _ = run_block(cartpole_demos, [4], backend=backend)
    assert c[4] != a[3]


def assert_seed_3_same_in_any_block(demos, episodes, **cfg):
    """Seed 3 alone, in [0, 1, 2, 3] and in [3, 7, 8, 9]: the same records and the same final networks,
    Adam state and replay, bit for bit, though its block-mates finish at other times (so it runs in
    blocks of 4, 3, 2 and 1 seeds). Returns the runs."""
    runs = {tuple(s): run_block(demos, s, episodes=episodes, **cfg) for s in ([3], [0, 1, 2, 3], [3, 7, 8, 9])}
    alone, alone_agent = runs[(3,)]
    for seeds, (records, agent) in runs.items():
        k = seeds.index(3)
        assert records[3] == alone[3]
        for name in ("theta", "target", "adam_m", "adam_v", "adam_t", "updates"):
            assert np.array_equal(getattr(agent.nets, name)[k], getattr(alone_agent.nets, name)[0]), name
        for name in ("table", "priority", "leaf", "block_sum"):
            assert np.array_equal(getattr(agent.replay, name)[k], getattr(alone_agent.replay, name)[0]), name
    assert runs[(0, 1, 2, 3)][0][0] != alone[3]  # the block-mates are runs of their own
    for seeds in ([0, 1, 2, 3], [3, 7, 8, 9]):
        ends = {s: r[-1]["env_steps"] for s, r in runs[tuple(seeds)][0].items()}
        assert len(set(ends.values())) >= 3  # they stopped at different times
    return runs


def test_a_seed_runs_the_same_in_any_block(cartpole_demos, backend):
    """With demonstrations; the agent part of the replay is small so that it wraps."""
    runs = assert_seed_3_same_in_any_block(cartpole_demos, 4, buffer_size=150, target_update=50, backend=backend)
    assert runs[(3,)][1].replay.agent_added[0] > 150  # the ring wrapped


def test_a_seed_runs_the_same_in_any_block_without_demos(backend):
    """No demonstrations, updates every 2nd step once 40 transitions are in (seeds reach that at other
    steps, so part of a block updates alone), epsilon decay, gradient clipping."""
    runs = assert_seed_3_same_in_any_block(None, 3, learning_starts=40, train_freq=2, buffer_size=300,
                                           epsilon_start=1.0, epsilon_decay_steps=100, max_grad_norm=0.5,
                                           backend=backend)
    agent = runs[(3,)][1]
    assert 0 < agent.nets.updates[0] < agent.replay.agent_added[0] / 2


def test_taken_rows_are_a_stack_of_their_own():
    """A working stack of some seeds (what ``learn`` runs once a seed has stopped): its views share its
    own arrays (the online and target nets of the paired forward pass included), and ``put`` brings
    them back."""
    agent = DQfD(4, 2, DQfDConfig(), seeds=[0, 1, 2])
    nets = agent.nets
    part = nets.take(np.array([0, 2]))
    part.theta += 1.0
    part.target -= 1.0
    x = np.ones((2, 5, 3), np.float32)
    q_online, q_target = stacked_forward(part.pair_mats, x)
    assert np.array_equal(q_online, stacked_forward(part.mats, x))
    assert np.array_equal(q_target, stacked_forward(part.target_mats, x))
    before = nets.theta[1].copy()
    nets.put(np.array([0, 2]), part)
    assert np.array_equal(nets.theta[[0, 2]], part.theta) and np.array_equal(nets.target[[0, 2]], part.target)
    assert np.array_equal(nets.theta[1], before)


class RecordingVectorEnv(VectorCartPole):
    """VectorCartPole that records the ``active`` mask of every step."""

    def __init__(self, n):
        super().__init__(n)
        self.masks = []

    def step(self, actions, active=None):
        self.masks.append(np.array(active))
        return super().step(actions, active)


def test_a_seed_that_has_run_its_episodes_stops(cartpole_demos):
    seeds = [0, 1, 2]
    agent = DQfD(4, 2, DQfDConfig(pretrain_steps=30, epsilon=0.3), seeds=seeds, demos=cartpole_demos)
    venv = RecordingVectorEnv(3)
    out = list(agent.learn(venv, 3))
    masks = np.array(venv.masks)
    for k in range(3):
        records = [r for i, r in out if i == k]
        assert [r.episode for r in records] == [1, 2, 3]
        assert records[-1].env_steps == sum(r.length for r in records) == masks[:, k].sum()
        assert not masks[records[-1].env_steps:, k].any()  # never stepped after its last episode
        assert venv.steps[k] == records[-1].length  # its environment is left as the episode ended
        assert all(r.true_return == r.agent_return == r.length and r.knowledge_share == 0.0 for r in records)
    assert len({r.env_steps for i, r in out if r.episode == 3}) == 3
    assert masks.shape[0] == max(r.env_steps for _, r in out)


def test_one_gymnasium_env_is_a_block_of_one(cartpole_demos):
    """A one-seed learner on a plain gymnasium CartPole gives what it gives on VectorCartPole(1)."""
    from suites.envs.cartpole import make_cartpole

    cfg = DQfDConfig(pretrain_steps=30, epsilon=0.3)
    a = DQfD(4, 2, cfg, seeds=[5], demos=cartpole_demos)
    b = DQfD(4, 2, cfg, seeds=[5], demos=cartpole_demos)
    ra = [(i, r.as_dict() | {"wall_time": 0}) for i, r in a.learn(make_cartpole(), 2)]
    rb = [(i, r.as_dict() | {"wall_time": 0}) for i, r in b.learn(VectorCartPole(1), 2)]
    assert ra == rb
    with pytest.raises(ValueError):
        next(DQfD(4, 2, cfg, seeds=[5, 6], demos=cartpole_demos).learn(VectorCartPole(3), 1))


def test_pretraining_then_short_run_learns(cartpole_demos, backend):
    # observed (numpy backend, seeds 0-9): after 800 pre-training updates the mean greedy return over 3
    # episodes is 274-479 (median ~390; 468 for seed 0); a random policy scores ~22. The bar is far below that.
    agent = DQfD(4, 2, DQfDConfig(pretrain_steps=800, backend=backend), seeds=[0], demos=cartpole_demos)
    assert np.mean(greedy_returns(agent.policy(0), 3, seed=123)) < 100  # the untrained net does not balance
    agent.pretrain()
    assert np.mean(greedy_returns(agent.policy(0), 3, seed=123)) > 150
    records = [r for _, r in agent.learn(VectorCartPole(1), 3)]
    assert np.mean([r.true_return for r in records]) > 150
    assert records[-1].env_steps == sum(r.length for r in records)
    assert all(r.knowledge_share == 0.0 and r.agent_return == r.true_return for r in records)


def test_runs_without_demonstrations():
    agent = DQfD(4, 2, DQfDConfig(buffer_size=500), seeds=[0, 1], demos=None)
    records = list(agent.learn(VectorCartPole(2), 4))
    for k in (0, 1):
        steps = [r.env_steps for i, r in records if i == k][-1]
        assert agent.replay.n_demo == 0 and agent.replay.agent_added[k] == steps
        assert 0 < agent.nets.updates[k] <= steps
