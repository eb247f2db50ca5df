"""The compiled DQfD backend (rlbnk_baselines/dqfd_numba.py) against the numpy reference (rlbnk_baselines/dqfd_numpy.py,
rlbnk_baselines/replay.py): the same draws, the same update to float32 rounding, the same greedy actions.
(Both against torch, and each seed's independence of its block, are in tests/test_dqfd.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from rlbnk_baselines import dqfd_numba as K
from rlbnk_baselines.dqfd import DQfD, DQfDConfig
from test_dqfd import add, agent_transition, fake_demos


def filled(backend: str, seeds=(0, 1, 2), rows: int = 300, **cfg):
    """A block whose replays hold demonstrations and agent rows with spread-out priorities."""
    agent = DQfD(4, 2, DQfDConfig(buffer_size=400, tree_block=8, backend=backend, **cfg), seeds=list(seeds),
                 demos=fake_demos(40))
    rng = np.random.default_rng(7)
    for k in range(len(seeds)):
        add(agent.replay, [agent_transition(rng)._replace(reward=float(rng.normal())) for _ in range(rows)], seed=k)
        idx = np.arange(agent.replay.size()[k])[None]
        agent.replay.update_priorities(np.array([k]), idx, rng.exponential(1.0, idx.shape) ** 3)
    return agent


def test_tanh_is_within_float32_rounding_of_the_exact_one():
    x = np.concatenate([np.linspace(-12, 12, 200_001), [0.0, 1e-8, -1e-8, 3e-4, 40.0, -40.0]]).astype(np.float32)
    y = x.copy().reshape(1, -1)
    K.tanh_inplace(y)
    exact = np.tanh(x.astype(np.float64))
    assert np.abs(y[0] - exact).max() < 3e-7
    grid = y[0, :200_001]  # of a grid symmetric about 0
    assert np.all(np.abs(y) <= 1.0) and np.array_equal(grid[::-1], -grid)  # bounded and odd


def test_the_compiled_draw_is_the_numpy_draw():
    """Rows identical, importance weights to the last bits, for every seed, over many batches,
    uniforms at 0 and just below 1 included."""
    agent = filled("numpy")
    rp = agent.replay
    w = K.work(4, 64, 2, 64, rp.n_blocks, rp.block)
    rng = np.random.default_rng(0)
    batches = [rng.random((3, 64)) for _ in range(40)] + [np.zeros((3, 64)), np.nextafter(np.ones((3, 64)), 0.0)]
    for u in batches:
        beta = rng.uniform(0.4, 1.0, 3)
        idx, weights = rp.sample(np.arange(3), u, beta)
        for k in range(3):
            K.sample(rp.leaf[k], rp.block_sum[k], rp.size()[k], rp.block, u[k], beta[k], w)
            assert np.array_equal(w.idx, idx[k])
            np.testing.assert_allclose(w.weights, weights[k], rtol=1e-12)


def test_one_compiled_update_is_the_numpy_update():
    """From the same state and uniforms: the same rows drawn, and parameters, Adam moments, priorities
    and block sums after the step equal to float32 rounding (tanh and the BLAS differ in the last bits)."""
    a, b = filled("numpy"), filled("numba")
    for name in ("theta", "target", "adam_m", "adam_v"):
        assert np.array_equal(getattr(a.nets, name), getattr(b.nets, name))
    u = np.random.default_rng(3).random((3, 64))
    beta = np.array([0.6, 0.7, 0.8])
    for step in range(3):
        ia, ib = a.train_step(a.nets, np.arange(3), u, beta), b.train_step(b.nets, np.arange(3), u, beta)
        assert np.array_equal(ia["idx"], ib["idx"])
        # the same priorities before the first step; after it they carry the last bits of |TD|
        np.testing.assert_allclose(ib["weights"], ia["weights"], rtol=1e-12 if step == 0 else 1e-5)
        np.testing.assert_allclose(ib["td_abs"], ia["td_abs"], rtol=1e-4, atol=1e-5)
        u = np.random.default_rng(10 + step).random((3, 64))
    np.testing.assert_allclose(b.nets.theta, a.nets.theta, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(b.nets.adam_v, a.nets.adam_v, rtol=1e-3, atol=1e-12)
    np.testing.assert_allclose(b.replay.priority, a.replay.priority, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(b.replay.block_sum, a.replay.block_sum, rtol=1e-4)
    assert list(b.nets.adam_t) == list(a.nets.adam_t) == [3, 3, 3] and list(b.nets.updates) == [3, 3, 3]
    assert not np.array_equal(b.nets.theta, filled("numba").nets.theta)  # it did move


def test_the_target_copy_comes_every_target_update_updates():
    agent = filled("numba", target_update=2)
    u = np.random.default_rng(0).random((3, 64))
    first = agent.nets.target.copy()
    agent.train_step(agent.nets, np.arange(3), u, np.full(3, 0.6))
    assert np.array_equal(agent.nets.target, first)
    agent.train_step(agent.nets, np.arange(3), u, np.full(3, 0.6))
    assert np.array_equal(agent.nets.target, agent.nets.theta)


def test_greedy_actions_and_q_values_are_the_numpy_ones():
    a, b = filled("numpy"), filled("numba")
    obs = np.random.default_rng(1).standard_normal((200, 4)).astype(np.float32)
    for k in range(3):
        qa, qb = a.policy(k).q_values(obs), b.policy(k).q_values(obs)
        np.testing.assert_allclose(qb, qa, rtol=1e-5, atol=1e-6)
        clear = np.abs(qa[:, 1] - qa[:, 0]) > 1e-4
        assert np.array_equal(b.policy(k).act_batch(obs)[clear], a.policy(k).act_batch(obs)[clear])
    assert np.array_equal(b.act_batch(obs[:3]), [b.policy(k).act(obs[k]) for k in range(3)])


def test_every_blas_the_update_uses_runs_one_thread():
    """numba's products call SciPy's OpenBLAS, loaded after numpy's: the learner limits both."""
    from threadpoolctl import threadpool_info

    DQfD(4, 2, DQfDConfig(backend="numba"), seeds=[0], demos=None)
    blas = [lib for lib in threadpool_info() if lib["user_api"] == "blas"]
    assert blas and all(lib["num_threads"] == 1 for lib in blas)


def test_an_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend"):
        DQfDConfig(backend="jax")


def test_the_warm_up_compiles_the_signatures_the_learner_calls():
    """After ``warm_up`` a learner's first update, action and Q values compile nothing new: what a
    run's driver compiles once is what its workers load."""
    K.warm_up()
    before = {f: len(getattr(K, f).signatures) for f in ("train", "act", "q_values", "sample", "loss_and_grad")}
    agent = filled("numba")
    u = np.random.default_rng(0).random((3, 66))[:, 2:]  # a strided view, as learn passes
    agent.backend.train_step(agent.nets, agent.replay, np.arange(3), u, np.full(3, 0.6))
    agent.act_batch(np.zeros((3, 4), np.float32))
    agent.policy(1).q_values(np.zeros((5, 4), np.float32))
    assert {f: len(getattr(K, f).signatures) for f in before} == before
