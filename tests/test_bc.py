"""Behaviour cloning: imitation accuracy on CartPole, an honest held-out split, early stopping, determinism."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from rlbnk_baselines.bc import BCConfig, train_bc


@pytest.fixture(scope="module")
def cartpole_policy(cartpole_demos):
    return train_bc(cartpole_demos, 2, BCConfig(), seed=0)


def test_bc_reaches_the_experts_action_on_heldout_states(cartpole_demos, cartpole_policy):
    policy = cartpole_policy
    held = policy.heldout_index
    assert len(held) == 400  # 20% of 2000, shuffled over all episodes
    assert held.max() > 1500 and held.min() < 500
    acc = float(np.mean(policy.act_batch(cartpole_demos.obs[held]) == cartpole_demos.actions[held]))
    assert acc == pytest.approx(policy.heldout_accuracy, abs=1e-6)
    assert acc >= 0.95
    assert policy.train_accuracy >= 0.95
    assert all(policy.act(cartpole_demos.obs[i]) == policy.act_batch(cartpole_demos.obs[i: i + 1])[0] for i in held[:20])
    assert isinstance(policy.act(cartpole_demos.obs[0]), int)


def test_bc_agrees_with_the_expert_on_fresh_expert_states(cartpole_expert, cartpole_policy):
    from suites.execution.demos import collect
    from suites.envs.cartpole import make_cartpole

    policy, meta = cartpole_expert
    fresh = collect(policy, make_cartpole(), 1000, 1, meta)
    # observed ~0.96-0.99 over training seeds; states of new expert episodes
    assert np.mean(cartpole_policy.act_batch(fresh.obs) == fresh.actions) >= 0.9


def test_heldout_split_is_really_held_out():
    # labels are coin flips: whatever the net memorises, held-out accuracy stays near chance
    rng = np.random.default_rng(0)
    demos = SimpleNamespace(obs=rng.standard_normal((1000, 4)).astype(np.float32),
                            actions=rng.integers(0, 2, 1000).astype(np.int64))
    policy = train_bc(demos, 2, BCConfig(max_epochs=60, patience=60, lr=1e-2), seed=0)
    _, train_loss, heldout_loss = policy.history[-1]
    assert train_loss < heldout_loss - 0.02  # by the end it fits the training split, not the held-out one
    assert policy.heldout_accuracy < 0.62  # 200 held-out coin flips: chance 0.5 +- 0.035
    assert len(policy.heldout_index) == 200 and len(np.unique(policy.heldout_index)) == 200


def test_early_stopping_keeps_the_best_heldout_epoch():
    rng = np.random.default_rng(1)
    obs = rng.standard_normal((400, 4)).astype(np.float32)
    noisy = (obs[:, 0] > 0).astype(np.int64)
    flip = rng.random(400) < 0.3
    demos = SimpleNamespace(obs=obs, actions=np.where(flip, 1 - noisy, noisy))
    policy = train_bc(demos, 2, BCConfig(max_epochs=200, patience=5, lr=1e-2), seed=0)
    losses = [h[2] for h in policy.history]
    assert policy.epochs < 200  # stopped early
    assert policy.epochs == policy.best_epoch + 5
    assert policy.heldout_loss == pytest.approx(min(losses), rel=1e-6)
    assert losses[policy.best_epoch - 1] == pytest.approx(min(losses), rel=1e-6)


def test_same_seed_same_policy():
    rng = np.random.default_rng(2)
    obs = rng.standard_normal((300, 4)).astype(np.float32)
    demos = SimpleNamespace(obs=obs, actions=(obs[:, 1] > 0).astype(np.int64))
    cfg = BCConfig(max_epochs=15)
    a, b, c = train_bc(demos, 2, cfg, seed=5), train_bc(demos, 2, cfg, seed=5), train_bc(demos, 2, cfg, seed=6)
    assert all(np.array_equal(x, y) for x, y in zip(a.net.weights, b.net.weights))
    assert np.array_equal(a.heldout_index, b.heldout_index)
    assert not np.array_equal(a.heldout_index, c.heldout_index)


def test_rejects_bad_input():
    with pytest.raises(ValueError):
        train_bc(SimpleNamespace(obs=np.zeros((4, 2), np.float32), actions=np.array([0, 1, 2, 0])), 2)
    with pytest.raises(ValueError):
        BCConfig(val_fraction=1.0)


def test_stacked_act_gives_each_row_its_own_policys_action(cartpole_demos):
    from rlbnk_baselines.bc import stacked_act
    from rlbnk_baselines.obs_scale import ObsScale

    policies = [train_bc(cartpole_demos, 2, BCConfig(max_epochs=3), seed=s) for s in range(3)]
    act_rows = stacked_act(policies)
    rng = np.random.default_rng(0)
    obs = np.concatenate([cartpole_demos.obs, rng.normal(scale=0.5, size=(400, 4)).astype(np.float32)])
    obs = obs[: len(obs) // 3 * 3].reshape(-1, 3, 4)  # (steps, rows, d): row i is policy i's
    got = np.stack([act_rows(o) for o in obs])
    want = np.array([[policies[i].act(o[i]) for i in range(3)] for o in obs])
    assert np.array_equal(got, want)
    assert len(np.unique(want)) == 2  # both actions occur: the rows were really compared
    scaled = train_bc(cartpole_demos, 2, BCConfig(max_epochs=1), seed=0, obs_scale=ObsScale(-np.ones(4), np.ones(4)))
    with pytest.raises(ValueError, match="obs_scale"):
        stacked_act([policies[0], scaled])
