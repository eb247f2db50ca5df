"""Tests of the headless PLE Catcher against real-PLE traces and the spec's numbers
(``docs/ple-games.md`` section 2)."""

from __future__ import annotations

import random

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from suites.envs.ple import ENV_IDS, Catcher, register_envs, round_half_away

GAME = "catcher"  # the real-PLE traces of tests/data/ple_traces this module replays (conftest.py)

LEFT, RIGHT, NOOP = Catcher.ACTION_LEFT, Catcher.ACTION_RIGHT, Catcher.ACTION_NOOP


def states(env, actions):
    return [env.step(a)[4]["state"] for a in actions]


def set_state(env, px, vel, fx, fy):
    """Place paddle and fruit directly (white-box, for geometry tests)."""
    env._px, env._vel, env._fx, env._fy = px, vel, fx, fy


# ---------------------------------------------------------------- real PLE traces
def test_traces_present(traces):
    assert all(t["game"] == GAME for t in traces)


def test_replay_real_ple_trace(trace, replay):
    assert trace["game"] == "catcher"
    replay(Catcher(max_steps=None, **trace["kwargs"]), trace)


# ------------------------------------------------------- spec section 2.8 numbers
def test_reference_initial_states():
    env = Catcher()
    _, info = env.reset(seed=24)
    assert info["state"] == {"player_x": 25, "player_vel": 0.0, "fruit_x": 16, "fruit_y": -16}
    _, info = env.reset()  # PLE's p.init()
    assert (info["state"]["fruit_x"], info["state"]["fruit_y"]) == (8, -8)


def _reference_start(int_conversion):
    # The spec's action sequence starts from a fruit at (24, -16): with rng=24 that
    # is the 4th init (construction + 3 more init/reset_game calls).
    env = Catcher(int_conversion=int_conversion)
    env.reset(seed=24)
    for _ in range(3):
        _, info = env.reset()
    assert (info["state"]["fruit_x"], info["state"]["fruit_y"]) == (24, -16)
    return env


def test_reference_trajectory_trunc():
    env = _reference_start("trunc")
    got = states(env, [RIGHT] * 8 + [NOOP] * 4 + [LEFT] * 4)
    expected = [
        (26, 1.2096, 24, -13), (28, 2.2982, 24, -10), (31, 3.278, 24, -7),
        (35, 4.1598, 24, -4), (39, 4.9534, 24, -1), (44, 5.6677, 24, 1),
        (50, 6.3105, 24, 3), (51, 0, 24, 5), (51, 0, 24, 7), (51, 0, 24, 9),
        (51, 0, 24, 11), (51, 0, 24, 13), (49, -1.2096, 24, 15),
        (46, -2.2982, 24, 17), (42, -3.278, 24, 19), (37, -4.1598, 24, 21),
    ]
    for s, (px, vel, fx, fy) in zip(got, expected):
        assert (s["player_x"], s["fruit_x"], s["fruit_y"]) == (px, fx, fy)
        # The spec prints velocities to 4 decimals.
        assert s["player_vel"] == pytest.approx(vel, abs=5e-5)


def test_reference_trajectory_round():
    env = _reference_start("round")
    got = states(env, [RIGHT] * 8)
    assert [s["player_x"] for s in got[:7]] == [27, 29, 32, 36, 41, 47, 51]
    assert [s["fruit_y"] for s in got[:3]] == [-14, -12, -10]


def test_pushes_from_rest():
    env = Catcher()
    env.reset(seed=0)
    vels = [s["player_vel"] for s in states(env, [RIGHT] * 7)]
    assert vels == pytest.approx([1.2096, 2.29824, 3.278016, 4.1598144, 4.95343296,
                                  5.667689664, 6.3105206976], abs=1e-12)


def test_fruit_fall_pattern_trunc_and_round():
    # Truncation: 3 px per frame while y <= -3, then 2 (spec 2.5 step 5).
    env = Catcher()
    env.reset(seed=0)
    set_state(env, 25, 0.0, 8, -28)
    ys = [s["fruit_y"] for s in states(env, [NOOP] * 12)]
    assert ys == [-25, -22, -19, -16, -13, -10, -7, -4, -1, 1, 3, 5]
    env = Catcher(int_conversion="round")
    env.reset(seed=0)
    set_state(env, 25, 0.0, 8, -28)
    ys = [s["fruit_y"] for s in states(env, [NOOP] * 4)]
    assert ys == [-26, -24, -22, -20]


def test_catch_window_64():
    # At 64x64 a catch happens exactly when -8 < fx - px < 9 and 55 < fy < 62 (spec 2.5).
    env = Catcher()
    env.reset(seed=3)
    px = 30
    for dx in range(-12, 14):
        for fy in range(50, 64):
            set_state(env, px, 0.0, px + dx, fy)
            env._lives = 3
            _, reward, *_ = env.step(NOOP)
            assert (reward == 1.0) == (-8 < dx < 9 and 55 < fy < 62), (dx, fy)


def test_paddle_clamp():
    env = Catcher()
    env.reset(seed=0)
    s = states(env, [RIGHT] * 30)[-1]
    assert (s["player_x"], s["player_vel"]) == (64 - 13, 0.0)
    s = states(env, [LEFT] * 30)[-1]
    assert (s["player_x"], s["player_vel"]) == (0, 0.0)


def test_miss_and_game_over_rewards():
    env = Catcher()
    env.reset(seed=0)
    rewards, terminated = [], False
    while not terminated:
        _, reward, terminated, truncated, _ = env.step(LEFT)
        rewards.append(reward)
        assert not truncated
    misses = [r for r in rewards if r != 0.0]
    assert misses[-1] == -6.0 and env.lives == 0
    assert env.score == sum(rewards)
    # A finished game is not stepped any more (PLE returns reward 0).
    before = env.get_state()
    _, reward, terminated, _, info = env.step(RIGHT)
    assert (reward, terminated, info["state"]) == (0.0, True, before)


# ----------------------------------------------------------------------- options
def test_round_half_away_from_zero():
    assert [round_half_away(v) for v in (-25.97, 25.5, -0.5, 2.5, -2.5, 0.49999999999999994,
                                         -0.49999999999999994, 3.2, -3.7)] == [
        -26, 26, -1, 3, -3, 0, 0, 3, -4]
    assert Catcher(int_conversion="round").reset(seed=24)[1]["state"]["player_x"] == 26
    with pytest.raises(ValueError):
        Catcher(int_conversion="floor")


def test_reward_overrides(traces):
    trace = traces[0]
    custom = {"positive": 2.0, "negative": -0.5, "loss": -10.0, "tick": 0.25}
    env = Catcher(max_steps=None, reward_values=custom)
    env.reset(seed=trace["seed"])
    seen = set()
    for rec in trace["steps"]:
        _, reward, terminated, _, info = env.step(rec["a"])
        assert info["state"] == rec["s"]  # rewards do not change the dynamics
        expected = {0.0: 0.25, 1.0: 2.25, -1.0: -0.25, -6.0: -10.25}[rec["r"]]
        assert reward == pytest.approx(expected, abs=1e-9)
        seen.add(rec["r"])
        if terminated:
            env.reset()
    assert seen == {0.0, 1.0, -1.0, -6.0}
    with pytest.raises(KeyError):
        Catcher(reward_values={"postive": 1.0})


def test_max_steps_truncation():
    env = Catcher(max_steps=5)
    for _ in range(2):
        env.reset(seed=0)
        flags = [env.step(NOOP)[2:4] for _ in range(5)]
        assert flags == [(False, False)] * 4 + [(False, True)]
    assert Catcher().max_steps == 1000
    env = gym.make("PLE-Catcher-v0", max_steps=3)
    env.reset(seed=0)
    assert [env.step(NOOP)[3] for _ in range(3)] == [False, False, True]


def test_frame_skip_repeats_action_and_sums_rewards():
    single, double = Catcher(max_steps=None), Catcher(frame_skip=2, max_steps=None)
    single.reset(seed=5)
    double.reset(seed=5)
    rng = random.Random(0)
    for _ in range(600):
        a = rng.randrange(3)
        r1 = single.step(a)
        if r1[2]:
            r2 = (None, 0.0)
        else:
            r2 = single.step(a)
        out = double.step(a)
        assert out[4]["state"] == single.get_state()
        assert out[1] == r1[1] + r2[1]
        assert out[2] == (single.lives == 0)
        if out[2]:
            single.reset()
            double.reset()


def test_larger_screen_constants():
    env = Catcher(width=256, height=256)
    assert (env.fruit_size, env.paddle_width, env.paddle_height, env.paddle_y) == (15, 51, 10, 243)
    assert env.paddle_push == pytest.approx(5.376)
    assert env.fruit_fall == pytest.approx(8.1067, abs=1e-4)
    assert env.reset(seed=1)[1]["state"]["player_x"] == 102
    assert Catcher(256, 256, int_conversion="round").reset(seed=1)[1]["state"]["player_x"] == 103


# ------------------------------------------------------------- gymnasium contract
def test_seeding_determinism():
    def trajectory(seed):
        env = Catcher()
        obs, _ = env.reset(seed=seed)
        rng = random.Random(1)
        out = [obs.tolist()]
        for _ in range(800):
            obs, reward, terminated, truncated, _ = env.step(rng.randrange(3))
            out.append((obs.tolist(), reward, terminated, truncated))
            if terminated or truncated:
                out.append(env.reset()[0].tolist())
        return out

    assert trajectory(11) == trajectory(11)
    assert trajectory(11) != trajectory(12)
    # Reseeding the same instance restarts the same trajectory.
    env = Catcher()
    first = env.reset(seed=4)[0].tolist()
    env.step(RIGHT)
    env.reset()
    assert env.reset(seed=4)[0].tolist() == first


@pytest.mark.parametrize("kwargs", [{}, {"width": 256, "height": 256},
                                    {"width": 100, "height": 80, "int_conversion": "round"}])
def test_observations_stay_in_space(kwargs):
    env = Catcher(max_steps=None, **kwargs)
    obs, _ = env.reset(seed=2)
    rng = random.Random(2)
    for _ in range(3000):
        assert env.observation_space.contains(obs), obs
        obs, _, terminated, _, info = env.step(rng.choice([LEFT, RIGHT, NOOP, RIGHT]))
        assert obs.dtype == np.float64
        if terminated:
            assert env.observation_space.contains(obs), obs
            obs, _ = env.reset()


def test_spaces_and_action_order():
    env = Catcher()
    assert env.action_space == gym.spaces.Discrete(3)
    assert Catcher.ACTION_NAMES == ("left", "right", "noop")
    assert [Catcher.ACTION_NAMES[a] for a in Catcher.PHYSICAL_ORDER] == ["left", "noop", "right"]
    assert Catcher.STATE_KEYS == ("player_x", "player_vel", "fruit_x", "fruit_y")
    env.reset(seed=0)
    assert env.step(np.int64(RIGHT))[4]["state"]["player_vel"] > 0
    assert env.step(LEFT)[4]["state"]["player_vel"] < 0
    with pytest.raises(KeyError):
        env.step(3)
    assert Catcher(dtype=np.float32).reset(seed=0)[0].dtype == np.float32


def test_check_env_and_make():
    register_envs()  # a second registration is a no-op
    assert ENV_IDS["PLE-Catcher-v0"] == "suites.envs.ple.catcher:Catcher"
    env = gym.make("PLE-Catcher-v0")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=24)
    assert info["state"] == {"player_x": 25, "player_vel": 0.0, "fruit_x": 16, "fruit_y": -16}
    assert obs.tolist() == [25.0, 0.0, 16.0, -16.0]
    check_env(gym.make("PLE-Catcher-v0", render_mode="rgb_array").unwrapped)


def test_render():
    env = Catcher(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8
    assert frame[env.paddle_y, env.get_state()["player_x"]].any()  # paddle pixel lit
    env = Catcher(width=100, height=80, render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (80, 100, 3)
    assert Catcher().render() is None
