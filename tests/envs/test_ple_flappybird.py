"""Tests of the headless PLE FlappyBird against real-PLE traces and the spec's
numbers (``docs/ple-games.md`` section 3)."""

from __future__ import annotations

import random

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from suites.envs.ple import ENV_IDS, FlappyBird, register_envs

GAME = "flappybird"  # the real-PLE traces of tests/data/ple_traces this module replays (conftest.py)

FLAP, NOOP = FlappyBird.ACTION_FLAP, FlappyBird.ACTION_NOOP


def pipe_policy(state, margin=35):
    """A simple controller that survives several hundred frames from seed 24."""
    falling_low = state["player_y"] > state["next_pipe_bottom_y"] - margin
    return FLAP if falling_low and state["player_vel"] >= 0 else NOOP


def run_noop_episode(env):
    states, rewards = [], []
    terminated = False
    while not terminated:
        _, reward, terminated, _, info = env.step(NOOP)
        states.append(info["state"])
        rewards.append(reward)
    return states, rewards


# ---------------------------------------------------------------- real PLE traces
def test_traces_present(traces):
    assert all(t["game"] == GAME for t in traces)


def test_replay_real_ple_trace(trace, replay):
    assert trace["game"] == "flappybird"
    replay(FlappyBird(max_steps=None, **trace["kwargs"]), trace)


def test_replay_trace_in_round_mode(trace, replay):
    # Until a pipe is recycled every position is an integer, so both conversions
    # agree (spec 3.7); the traces' episodes all end before a recycle.
    replay(FlappyBird(max_steps=None, int_conversion="round", **trace["kwargs"]), trace)


# ------------------------------------------------------- spec section 3.7 numbers
def test_reference_initial_states():
    env = FlappyBird()
    _, info = env.reset(seed=24)
    assert info["state"] == {
        "player_y": 256, "player_vel": 0, "next_pipe_dist_to_player": 309,
        "next_pipe_top_y": 29, "next_pipe_bottom_y": 129,
        "next_next_pipe_dist_to_player": 453, "next_next_pipe_top_y": 107,
        "next_next_pipe_bottom_y": 207,
    }
    _, info = env.reset()  # PLE's extra p.init()
    assert (info["state"]["next_pipe_top_y"], info["state"]["next_next_pipe_top_y"]) == (144, 160)
    assert env._pipe_gap_y[2] == 178


def test_reference_noop_episode_and_carried_velocity():
    env = FlappyBird(max_steps=None)
    env.reset(seed=24)
    states, rewards = run_noop_episode(env)
    ys = [s["player_y"] for s in states]
    assert ys[:21] == [248, 240, 233, 227, 222, 218, 215, 213, 212, 212, 213, 215, 218,
                       222, 227, 233, 240, 248, 257, 267, 277]
    vels = [s["player_vel"] for s in states]
    assert vels[:20] == [-8, -8, -7, -6, -5, -4, -3, -2, -1, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    assert set(vels[19:]) == {10}
    assert len(states) == 33 and ys[-1] == 397
    assert rewards == [0.0] * 32 + [-5.0]
    # The velocity (10) carries over; 10 is not < 10, so the first frame gets no
    # gravity: 10 - 9 = +1 (spec 3.2).
    _, info = env.reset()
    assert info["state"]["player_vel"] == 10
    states, _ = run_noop_episode(env)
    assert states[0]["player_vel"] == 1
    assert len(states) == 19


def test_reset_with_seed_rebuilds_the_bird():
    env = FlappyBird()
    env.reset(seed=24)
    run_noop_episode(env)
    _, info = env.reset(seed=24)
    assert info["state"]["player_vel"] == 0


def test_holding_flap():
    env = FlappyBird()
    env.reset(seed=1)
    vels = [env.step(FLAP)[4]["state"]["player_vel"] for _ in range(6)]
    assert vels == [-8, 0, -8, 0, -8, 0]


def test_single_flap_from_rest():
    env = FlappyBird()
    env.reset(seed=1)
    ys = [env.step(NOOP)[4]["state"]["player_y"] for _ in range(12)]  # the start flap
    steps = [b - a for a, b in zip([256] + ys, ys)]
    assert steps == [-8, -8, -7, -6, -5, -4, -3, -2, -1, 0, 1, 2]


def test_scoring_schedule_and_recycling():
    # Points at steps 66, 102, 138, 179, 215, 251, 292 (gaps 36, 36, 41), spec 3.5.
    env = FlappyBird(max_steps=None)
    _, info = env.reset(seed=24)
    points, spacings = [], set()
    for t in range(1, 301):
        _, reward, terminated, _, info = env.step(pipe_policy(info["state"]))
        assert not terminated
        if reward:
            assert reward == 1.0
            points.append(t)
        if t == 100:
            # First recycle: x = 397.6, already moved once; spacing 165.6 (spec 3.5).
            assert env._pipe_x[0] == 397.6 - 4.0
            assert env._pipe_x[0] - env._pipe_x[2] == pytest.approx(165.6)
        if t >= 200:
            xs = sorted(env._pipe_x)
            spacings.update(round(b - a, 6) for a, b in zip(xs, xs[1:]))
    assert points == [66, 102, 138, 179, 215, 251, 292]
    assert spacings == {144.0, 164.0}  # the settled 144, 144, 164 pattern


def _collides(env, x, y, gap_top):
    """Place pipe 0 at x with its gap at gap_top (the others far right) and the bird
    at y with velocity 0, then report whether one NOOP step ends the game."""
    env.reset(seed=0)
    env._pipe_x[:] = [x, 1000.0, 1200.0]
    env._pipe_rx[:] = [env._conv(v) for v in env._pipe_x]
    env._pipe_gap_y[0] = gap_top
    env._y, env._vel = float(y), 0.0
    env._flapped = env._thrusting = False
    env._bird_top = env._conv(env._y) - 12
    env._bird_rect_left = env.bird_x - 17
    return env.step(NOOP)[2]


def test_hit_zone_geometry():
    # In the zone iff 31 < x and conv(x) < 100; safe there iff gap < y <= gap + 76.
    env = FlappyBird(max_steps=None)
    gap_top = 150
    for x in [20, 28, 31, 31.6, 32, 60, 99, 99.6, 100, 100.4, 104, 120]:
        in_zone = 31 < x and int(x) < 100
        for y in range(gap_top - 8, gap_top + 86, 3):
            safe = gap_top < y <= gap_top + 76
            assert _collides(env, x, y, gap_top) == (in_zone and not safe), (x, y)


def _place_bird(env, y, vel):
    """Put the bird at y with velocity vel, pipes far right (white-box)."""
    env.reset(seed=0)
    env._pipe_x[:] = [600.0, 744.0, 888.0]
    env._pipe_rx[:] = [600, 744, 888]
    env._y, env._vel = float(y), float(vel)
    env._flapped = env._thrusting = False
    env._bird_top = env._conv(env._y) - 12
    env._bird_rect_left = env.bird_x - 17


def test_ceiling_and_ground_kill():
    # Deaths are noticed one frame late: the check uses the position before the move.
    env = FlappyBird(max_steps=None)
    _place_bird(env, 5, -8)
    assert env.step(NOOP)[2:4] == (False, False)
    _, reward, terminated, _, info = env.step(NOOP)  # y = -2 <= 0: the ceiling kills
    assert (reward, terminated, info["state"]["player_y"]) == (-5.0, True, -8.0)
    assert env.step(FLAP)[1:3] == (0.0, True)  # finished games are not stepped
    _place_bird(env, 378, 10)
    assert env.step(NOOP)[2] is False  # 378 < 380.48
    _, reward, terminated, _, info = env.step(NOOP)
    assert (reward, terminated, info["state"]["player_y"]) == (-5.0, True, 398.0)


# ----------------------------------------------------------------------- options
def test_reward_overrides(traces):
    trace = traces[0]
    env = FlappyBird(max_steps=None, reward_values={"positive": 3.0, "loss": -1.5, "tick": 0.5})
    env.reset(seed=trace["seed"])
    mapping = {0.0: 0.5, 1.0: 3.5, -5.0: -1.0, -4.0: 2.0}
    for rec in trace["steps"]:
        _, reward, terminated, _, info = env.step(rec["a"])
        assert info["state"] == rec["s"]
        assert reward == mapping[rec["r"]]  # all multiples of 0.5: exact
        if terminated:
            env.reset()
    with pytest.raises(KeyError):
        FlappyBird(reward_values={"lose": -1.0})


def test_max_steps_truncation():
    env = FlappyBird(max_steps=10)
    for _ in range(2):
        env.reset(seed=0)
        flags = [env.step(NOOP)[2:4] for _ in range(10)]
        assert flags == [(False, False)] * 9 + [(False, True)]
    assert FlappyBird().max_steps == 1000
    env = gym.make("PLE-FlappyBird-v0", max_steps=2)
    env.reset(seed=0)
    assert [env.step(NOOP)[3] for _ in range(2)] == [False, True]


def test_frame_skip_repeats_action_and_sums_rewards():
    single, double = FlappyBird(max_steps=None), FlappyBird(frame_skip=2, max_steps=None)
    single.reset(seed=9)
    double.reset(seed=9)
    rng = random.Random(0)
    for _ in range(800):
        a = FLAP if rng.random() < 0.1 else NOOP
        first = single.step(a)
        second = (None, 0.0) if first[2] else single.step(a)
        out = double.step(a)
        assert out[4]["state"] == single.get_state()
        assert out[1] == first[1] + second[1]
        if out[2]:
            single.reset()
            double.reset()


def test_round_mode_matches_after_recycles():
    trunc, rnd = FlappyBird(max_steps=None), FlappyBird(max_steps=None, int_conversion="round")
    _, info_t = trunc.reset(seed=24)
    _, info_r = rnd.reset(seed=24)
    for _ in range(300):
        a = pipe_policy(info_t["state"])
        *_, info_t = trunc.step(a)
        *_, info_r = rnd.step(a)
        # Rounding moves only the collision rects, and at the default size no recycled
        # pipe position (397.6 - 4k) lies where trunc and round decide differently.
        assert info_t["state"] == info_r["state"]
    with pytest.raises(ValueError):
        FlappyBird(int_conversion="nearest")


# ------------------------------------------------------------- gymnasium contract
def test_seeding_determinism():
    def trajectory(seed):
        env = FlappyBird()
        obs, _ = env.reset(seed=seed)
        rng = random.Random(3)
        out = [obs.tolist()]
        for _ in range(600):
            obs, reward, terminated, truncated, _ = env.step(int(rng.random() < 0.15))
            out.append((obs.tolist(), reward, terminated, truncated))
            if terminated or truncated:
                out.append(env.reset()[0].tolist())
        return out

    assert trajectory(5) == trajectory(5)
    assert trajectory(5) != trajectory(6)


def test_observations_stay_in_space():
    env = FlappyBird(max_steps=None)
    rng = random.Random(4)
    obs, info = env.reset(seed=24)
    for t in range(3000):
        assert env.observation_space.contains(obs), obs
        if t < 400:
            a = pipe_policy(info["state"])  # long survival: covers recycled pipes
        else:
            a = FLAP if rng.random() < 0.12 else NOOP
        obs, _, terminated, _, info = env.step(a)
        assert obs.dtype == np.float64
        assert obs.tolist() == [info["state"][k] for k in FlappyBird.STATE_KEYS]
        if terminated:
            assert env.observation_space.contains(obs), obs
            obs, info = env.reset()


def test_spaces_and_action_order():
    env = FlappyBird()
    assert env.action_space == gym.spaces.Discrete(2)
    assert FlappyBird.ACTION_NAMES == ("flap", "noop")
    assert len(FlappyBird.STATE_KEYS) == 8
    env.reset(seed=0)
    env.step(NOOP)
    env.step(NOOP)
    assert env.step(np.int64(FLAP))[4]["state"]["player_vel"] == -8
    with pytest.raises(KeyError):
        env.step(2)
    assert FlappyBird(dtype=np.float32).reset(seed=0)[0].dtype == np.float32


def test_check_env_and_make():
    register_envs()  # a second registration is a no-op
    assert ENV_IDS["PLE-FlappyBird-v0"] == "suites.envs.ple.flappybird:FlappyBird"
    env = gym.make("PLE-FlappyBird-v0")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=24)
    assert obs.tolist() == [256, 0, 309, 29, 129, 453, 107, 207]
    check_env(gym.make("PLE-FlappyBird-v0", render_mode="rgb_array").unwrapped)


def test_render():
    env = FlappyBird(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (512, 288, 3) and frame.dtype == np.uint8
    assert tuple(frame[256, 57]) == (250, 200, 40)  # the bird
    assert FlappyBird().render() is None
