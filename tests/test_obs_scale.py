"""The fixed observation scaling (rlbnk_baselines.obs_scale) and the learners that take it: a learner with
``obs_scale`` is, bit for bit, the same learner without it on an environment (and demonstrations)
whose observations arrive scaled, while a guide's knowledge module goes on seeing raw observations."""

from __future__ import annotations

import dataclasses
import json
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

from rlbnk_baselines.bc import BCConfig, train_bc
from rlbnk_baselines.dqfd import DQfD, DQfDConfig
from rlbnk_baselines.obs_scale import ObsScale
from rlbnk_baselines.ppo import PPO, PPOConfig
from rlbnk.abstraction import Abstraction
from rlbnk.knowledge import KnowledgeModule
from rlbnk.policies import ConcatPolicy, SwitchPolicy
from suites.envs.cartpole import make_cartpole
from suites.envs.vector import VectorCartPole

# CartPole-sized ranges, deliberately asymmetric: an offset (not only a factor) must come out right
SCALE = ObsScale([-2.4, -3.0, -0.21, -3.5], [2.4, 2.0, 0.25, 3.0])


# ----------------------------------------------------------------- helpers
class PreScaled(gym.ObservationWrapper):
    """A gymnasium environment whose observations arrive already scaled."""

    def __init__(self, env: gym.Env, scale: ObsScale):
        super().__init__(env)
        self.scale = scale
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, env.observation_space.shape, np.float32)

    def observation(self, obs):
        return self.scale(obs)


class PreScaledVector:
    """A vector environment (rlbnk_baselines.vector_env protocol) whose observations arrive scaled; ``raw``
    is the unscaled array it returned last."""

    def __init__(self, venv, scale: ObsScale):
        self.venv, self.scale, self.num_envs = venv, scale, venv.num_envs

    def _out(self, raw):
        self.raw = raw
        return self.scale(raw)

    def reset(self, seeds):
        return self._out(self.venv.reset(seeds))

    def reset_done(self, mask):
        return self._out(self.venv.reset_done(mask))

    def step(self, actions, active=None):
        obs, *rest = self.venv.step(actions, active)
        return (self._out(obs), *rest)


class RawLookupGuide:
    """The reference's guide on a :class:`PreScaledVector`: it receives scaled observations, checks they
    are the environment's latest ones and answers ``guide`` on the raw ones behind them."""

    def __init__(self, guide, env: PreScaledVector):
        self.guide, self.env, self.extra_dim = guide, env, guide.extra_dim

    def _raw(self, obs):
        assert np.array_equal(obs, self.env.scale(self.env.raw))
        return self.env.raw

    def augment_batch(self, obs):
        return np.concatenate([obs, self.guide.extra_batch(self._raw(obs))], axis=1)

    def advise_batch(self, obs):
        return self.guide.advise_batch(self._raw(obs))


def knowledge_module(seed=0):
    """Confident in some abstract states only (noisy labels), so a switch guide leaves steps to PPO."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(scale=[0.2, 0.5, 0.05, 0.5], size=(2000, 4))
    actions = (obs[:, 3] + rng.normal(scale=0.5, size=2000) > 0).astype(int)
    return KnowledgeModule.fit(Abstraction(["x", "x_dot", "theta", "theta_dot"], [0.15, 0.8, 0.06, 0.0]),
                               obs, actions, 2)


def records_of(agent, env, episodes):
    out = {s: [] for s in agent.seeds}
    for i, r in agent.learn(env, episodes):
        out[agent.seeds[i]].append(dataclasses.replace(r, wall_time=0.0))
    return out


def scaled_demos(demos, scale):
    return SimpleNamespace(obs=scale(demos.obs), next_obs=scale(demos.next_obs), actions=demos.actions,
                           rewards=demos.rewards, terminated=demos.terminated, truncated=demos.truncated)


def raw_states(n=256, seed=0):
    """CartPole-like raw observations, some outside the scaling's range (it does not clip)."""
    rng = np.random.default_rng(seed)
    return rng.normal(scale=[1.0, 1.0, 0.1, 1.0], size=(n, 4)).astype(np.float32)


# ----------------------------------------------------------------- ObsScale
def test_maps_low_to_minus_one_high_to_one_midpoint_to_zero():
    low, high = np.array([0.0, -1.0, 10.0, 48.0]), np.array([288.0, 3.0, 11.0, 512.0])  # pixel-like and small
    scale = ObsScale(low, high)
    assert scale.dim == 4
    for x, want in ((low, -1.0), (high, 1.0), ((low + high) / 2, 0.0)):
        out = scale(x)
        assert out.dtype == np.float32 and out.shape == (4,)
        assert np.array_equal(out, np.full(4, want, np.float32))
    obs = np.random.default_rng(0).uniform(low - 50, high + 50, size=(3, 5, 4))
    out = scale(obs)  # (S, N, d); int and float64 inputs are cast to float32
    assert out.dtype == np.float32 and out.shape == (3, 5, 4)
    np.testing.assert_allclose(out, 2 * (obs - low) / (high - low) - 1, rtol=1e-5, atol=1e-5)
    assert np.array_equal(scale(obs[0]), out[0]) and np.array_equal(scale(obs[0, 2]), out[0, 2])
    assert np.array_equal(scale(np.array([[144, 1, 10, 280]])), [[0.0, 0.0, -1.0, 0.0]])
    # the formula, in float32 on float32 inputs
    x32 = obs.astype(np.float32)
    lo32, hi32 = low.astype(np.float32), high.astype(np.float32)
    assert np.array_equal(out, np.float32(2) * (x32 - lo32) / (hi32 - lo32) - np.float32(1))


@pytest.mark.parametrize("low, high, match", [
    ([0.0, 1.0], [1.0, 1.0], "index 1: high = 1.0 must be greater than low = 1.0"),
    ([0.0, 2.0, 0.0], [1.0, 1.0, 1.0], "index 1: high"),
    ([0.0, 1.0], [1.0, 1.0 + 1e-9], "index 1: high"),  # distinct in float64, one float32
    ([0.0, np.nan], [1.0, 2.0], "index 1: .* must be finite"),
    ([-np.inf, 0.0], [1.0, 2.0], "index 0: .* must be finite"),
    ([0.0, 1e39], [1.0, 2e39], "index 1: .* must be finite"),  # beyond float32
    ([0.0, -3e38], [1.0, 3e38], "index 1: high - low .* overflows"),
    ([[0.0, 1.0]], [[1.0, 2.0]], "1-D"),
    ([0.0, 1.0], [1.0, 2.0, 3.0], "same non-zero length"),
    ([], [], "same non-zero length"),
    (["a", 1.0], [1.0, 2.0], "numbers"),
])
def test_rejects_bad_ranges(low, high, match):
    with pytest.raises(ValueError, match=match):
        ObsScale(low, high)


def test_rejects_observations_of_another_dimension():
    with pytest.raises(ValueError, match="dimension 4 got observations of shape"):
        SCALE(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="obs_scale has dimension 4"):
        PPO(3, 2, obs_scale=SCALE)
    with pytest.raises(ValueError, match="obs_scale has dimension 4"):
        DQfD(3, 2, obs_scale=SCALE)
    demos = SimpleNamespace(obs=np.zeros((10, 3), np.float32), actions=np.zeros(10, np.int64))
    with pytest.raises(ValueError, match="obs_scale has dimension 4"):
        train_bc(demos, 2, obs_scale=SCALE)


def test_dict_round_trip_is_exact_through_json():
    scale = ObsScale([0.1, -7.3, 1e-3], [288.7, 3.0, 2e-3])
    data = json.loads(json.dumps(scale.to_dict()))
    assert set(data) == {"low", "high"} and all(isinstance(v, float) for v in data["low"] + data["high"])
    back = ObsScale.from_dict(data)
    assert back == scale and back != SCALE
    assert np.array_equal(back.low, scale.low) and back.low.dtype == np.float32
    x = np.random.default_rng(0).uniform(-10, 300, size=(50, 3))
    assert np.array_equal(back(x), scale(x))


# ----------------------------------------------------------------- PPO
def test_ppo_with_obs_scale_is_ppo_on_prescaled_observations():
    cfg = PPOConfig(update_timestep=128)
    scaled = PPO(4, 2, cfg, seeds=[3], obs_scale=SCALE)
    reference = PPO(4, 2, cfg, seeds=[3])
    # a short time limit, so that truncated episodes bootstrap from the critic on the next (scaled) state
    a = records_of(scaled, make_cartpole(max_episode_steps=30), 20)[3]
    b = records_of(reference, PreScaled(make_cartpole(max_episode_steps=30), SCALE), 20)[3]
    assert scaled.updates[0] >= 3 and sum(r.length == 30 for r in a) >= 3  # updates and truncations happened
    assert a == b
    assert np.array_equal(scaled.theta, reference.theta)
    # the scaling is not learned state: the same keys and shapes as without it
    plain = PPO(4, 2, cfg, seeds=[3])
    s, p = scaled.state_dict()[0], plain.state_dict()[0]
    assert s.keys() == p.keys() and all(np.shape(s[k]) == np.shape(p[k]) for k in s)
    # the greedy policy takes raw observations
    obs = raw_states()
    assert np.array_equal(scaled.policy(0).act_batch(obs), reference.policy(0).act_batch(SCALE(obs)))
    assert scaled.policy(0).act(obs[0]) == reference.policy(0).act(SCALE(obs[0]))
    # and the scaling did change the run
    assert records_of(PPO(4, 2, cfg, seeds=[3]), make_cartpole(max_episode_steps=30), 20)[3] != a


def test_ppo_concat_input_is_scaled_obs_and_knowledge_of_raw_obs():
    km = knowledge_module()
    agent = PPO(4, 2, PPOConfig(), seeds=[0], guide=ConcatPolicy(km), obs_scale=SCALE)
    assert agent.in_dim == 6
    obs = raw_states()
    p_raw, p_scaled = km.batch(obs), km.batch(SCALE(obs))
    assert not np.array_equal(p_raw, p_scaled)  # these states tell the two apart
    x = agent.inputs(obs)
    assert x.dtype == np.float32
    assert np.array_equal(x, np.concatenate([SCALE(obs), p_raw], axis=1).astype(np.float32))
    # without a scale, today's augmentation
    plain = PPO(4, 2, PPOConfig(), seeds=[0], guide=ConcatPolicy(km))
    assert np.array_equal(plain.inputs(obs), np.concatenate([obs, p_raw], axis=1).astype(np.float32))


def test_ppo_switch_advice_is_on_raw_obs():
    km = knowledge_module()
    agent = PPO(4, 2, PPOConfig(), seeds=[0], guide=SwitchPolicy(km, 0.8), obs_scale=SCALE)
    assert agent.in_dim == 4
    obs = raw_states()
    p_raw, p_scaled = km.batch(obs), km.batch(SCALE(obs))
    mask = p_raw.max(axis=1) > 0.8
    assert 0 < mask.sum() < len(obs) and not np.array_equal(mask, p_scaled.max(axis=1) > 0.8)
    actions, guided = agent.policy(0).decide_batch(obs)
    assert np.array_equal(guided, mask)
    assert np.array_equal(actions[mask], p_raw.argmax(axis=1)[mask])
    assert np.array_equal(agent.inputs(obs), SCALE(obs))


@pytest.mark.parametrize("kind", ["concat", "switch"])
def test_ppo_with_a_guide_and_obs_scale_is_the_guide_on_raw_obs_and_ppo_on_scaled_obs(kind):
    """Two seeds on VectorCartPole with the scale against the unscaled learner on pre-scaled
    observations whose guide is handed the raw ones: the same records and weights, bit for bit."""
    make_guide = {"concat": lambda: ConcatPolicy(knowledge_module()),
                  "switch": lambda: SwitchPolicy(knowledge_module(), 0.8)}[kind]
    cfg = PPOConfig(update_timestep=128)
    seeds = [1, 3]
    scaled = PPO(4, 2, cfg, seeds=seeds, guide=make_guide(), obs_scale=SCALE)
    a = records_of(scaled, VectorCartPole(2), 12)
    env = PreScaledVector(VectorCartPole(2), SCALE)
    reference = PPO(4, 2, cfg, seeds=seeds, guide=RawLookupGuide(make_guide(), env))
    b = records_of(reference, env, 12)
    assert a == b
    assert np.array_equal(scaled.theta, reference.theta) and (scaled.updates >= 1).all()
    share = [r.knowledge_share for rs in a.values() for r in rs]
    if kind == "switch":
        assert 0 < np.mean(share) < 1  # the guide and PPO both acted
    # a guide that saw the scaled observations would have run differently
    wrong = PPO(4, 2, cfg, seeds=seeds, guide=make_guide())
    assert records_of(wrong, PreScaledVector(VectorCartPole(2), SCALE), 12) != a


def test_ppo_obs_scale_none_is_no_argument():
    cfg = PPOConfig(update_timestep=128)
    for guide in (None, ConcatPolicy(knowledge_module())):
        a = PPO(4, 2, cfg, seeds=[0, 2], guide=guide, obs_scale=None)
        b = PPO(4, 2, cfg, seeds=[0, 2], guide=guide)
        assert records_of(a, VectorCartPole(2), 8) == records_of(b, VectorCartPole(2), 8)
        assert np.array_equal(a.theta, b.theta)


def test_ppo_scaled_seed_runs_the_same_in_any_block():
    cfg = PPOConfig(update_timestep=128)

    def run(seeds):
        agent = PPO(4, 2, cfg, seeds=seeds, guide=ConcatPolicy(knowledge_module()), obs_scale=SCALE)
        return records_of(agent, VectorCartPole(len(seeds)), 12)[3]

    assert run([3]) == run([0, 3, 7])


# ----------------------------------------------------------------- DQfD
@pytest.fixture(scope="module")
def short_demos(cartpole_demos):
    """The first 400 expert transitions; the last one marked truncated, so they end an episode."""
    demos = SimpleNamespace(**{k: np.asarray(getattr(cartpole_demos, k))[:400].copy()
                               for k in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated")})
    demos.truncated[-1] = True
    return demos


def dqfd_run(demos, env, seeds, obs_scale=None, episodes=3):
    cfg = DQfDConfig(pretrain_steps=60, epsilon=0.3, buffer_size=300, target_update=50)
    agent = DQfD(4, 2, cfg, seeds=seeds, demos=demos, obs_scale=obs_scale)
    return records_of(agent, env, episodes), agent


def test_dqfd_with_obs_scale_is_dqfd_on_prescaled_observations_and_demos(short_demos):
    seeds = [1, 3]
    a, scaled = dqfd_run(short_demos, VectorCartPole(2), seeds, SCALE)
    b, reference = dqfd_run(scaled_demos(short_demos, SCALE), PreScaledVector(VectorCartPole(2), SCALE), seeds)
    assert a == b
    for field in ("theta", "target", "adam_m", "adam_v", "updates"):
        assert np.array_equal(getattr(scaled.nets, field), getattr(reference.nets, field)), field
    assert np.array_equal(scaled.replay.table, reference.replay.table)  # agent and demo rows, scaled
    n_demo = scaled.replay.n_demo
    assert np.array_equal(scaled.replay.table[:, :n_demo, :4], np.broadcast_to(SCALE(short_demos.obs), (2, n_demo, 4)))
    assert (scaled.replay.agent_size > 0).all()
    obs = raw_states()
    for i in range(2):
        pol, ref = scaled.policy(i), reference.policy(i)
        assert np.array_equal(pol.q_values(obs), ref.q_values(SCALE(obs)))
        assert np.array_equal(pol.q_values(obs[0]), ref.q_values(SCALE(obs[0])))
        assert np.array_equal(pol.act_batch(obs), ref.act_batch(SCALE(obs)))
        assert pol.act(obs[5]) == ref.act(SCALE(obs[5]))
    assert np.array_equal(scaled.act_batch(obs[:2]), reference.act_batch(SCALE(obs[:2])))
    assert scaled.state_dict()[0].keys() == DQfD(4, 2).state_dict()[0].keys()
    assert dqfd_run(short_demos, VectorCartPole(2), seeds)[0] != a  # the scaling did change the run


def test_dqfd_obs_scale_none_is_no_argument(short_demos):
    cfg = DQfDConfig(pretrain_steps=30, epsilon=0.3)
    a, b = (DQfD(4, 2, cfg, seeds=[0, 2], demos=short_demos, **kw) for kw in ({"obs_scale": None}, {}))
    assert records_of(a, VectorCartPole(2), 2) == records_of(b, VectorCartPole(2), 2)
    assert np.array_equal(a.nets.params, b.nets.params) and np.array_equal(a.replay.table, b.replay.table)


# ----------------------------------------------------------------- BC
def test_bc_with_obs_scale_is_bc_on_prescaled_demonstrations(short_demos):
    cfg = BCConfig(max_epochs=8)
    scaled = train_bc(short_demos, 2, cfg, seed=4, obs_scale=SCALE)
    reference = train_bc(scaled_demos(short_demos, SCALE), 2, cfg, seed=4)
    assert all(np.array_equal(x, y) for x, y in zip(scaled.net.weights, reference.net.weights))
    assert scaled.history == reference.history and scaled.train_accuracy == reference.train_accuracy
    assert scaled.obs_scale == SCALE and reference.obs_scale is None
    obs = raw_states()
    assert np.array_equal(scaled.act_batch(obs), reference.act_batch(SCALE(obs)))
    assert scaled.act(obs[3]) == reference.act(SCALE(obs[3])) and scaled(obs[4]) == reference(SCALE(obs[4]))
    plain = train_bc(short_demos, 2, cfg, seed=4)
    assert not np.array_equal(plain.net.weights[0], scaled.net.weights[0])  # the scaling did change training
    none = train_bc(short_demos, 2, cfg, seed=4, obs_scale=None)
    assert all(np.array_equal(x, y) for x, y in zip(none.net.weights, plain.net.weights))
    assert np.array_equal(none.act_batch(obs), plain.act_batch(obs))


def test_the_shipped_observation_ranges_cover_what_the_experts_see():
    """obs_norm = "ranges" on every task: the experts' own episodes (plus random actions) land in
    [-1.5, 1.5] after scaling, so the ranges in tasks.toml are the observations' scale, not a guess."""
    from suites.definition.registry import load_tasks
    from suites.envs import make_env
    from suites.experts import load_expert

    for task in (t for t in load_tasks().values() if not t.variant_of):
        scale, (policy, _) = ObsScale(task.obs_low, task.obs_high), load_expert(task.env, task.expert)
        env, rng, seen = make_env(task), np.random.default_rng(0), []
        for episode in range(3):
            obs, _ = env.reset(seed=episode)
            for _ in range(300):
                action = policy(obs) if rng.random() > 0.3 else int(rng.integers(task.n_actions))
                obs, _, terminated, truncated, _ = env.step(int(action))
                seen.append(obs)
                if terminated or truncated:
                    break
        scaled = scale(np.array(seen))
        assert np.abs(scaled).max() <= 1.5, (task.name, np.abs(scaled).max(axis=0))
        assert np.abs(scaled).max(axis=0).min() > 0.1, task.name  # no coordinate squeezed to nothing
