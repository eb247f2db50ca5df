"""The PLE tasks (Catcher, FlappyBird): their experts, environments, features and NIW tables."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rlbnk.abstraction import Abstraction, niw_search
from suites.execution.demos import collect
from suites.envs import make_env
from suites.envs.ple import Catcher, FlappyBird
from suites.experts import available, load_expert
from suites.experts.ple import FlappyBirdController, catcher_controller, flappybird_controller
from suites.definition.registry import load_suite, load_tasks

PAPER_GRIDS = {  # the paper's Tables 3 and 4
    "catcher": {"distance_x": [7, 9, 11, 13, 15], "height_y": [34, 36, 38, 40, 42], "velocity_v": [3, 4, 5, 6, 7]},
    "flappybird": {"distance_y": [0, 5, 10, 15, 20], "distance_x": [20, 40, 60, 80, 100],
                   "velocity_v": [0, 2, 4, 6, 8]},
}
PAPER_MAXIMA = {"catcher": {"distance_x": 11, "height_y": 38, "velocity_v": 5},
                "flappybird": {"distance_y": 0, "distance_x": 60, "velocity_v": 2}}


@pytest.fixture(scope="module")
def tasks():
    return load_tasks()


def play(env, policy, episodes, seed, chain=False):
    """Episodes of ``policy``; ``chain`` resets without a seed after the first (PLE's reset_game)."""
    out = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=None if (chain and ep) else seed + ep)
        ret, steps, positives, negatives = 0.0, 0, 0, 0
        while True:
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            ret += reward
            steps += 1
            positives += reward > 0
            negatives += reward < 0
            if terminated or truncated:
                break
        out.append({"return": ret, "steps": steps, "terminated": terminated, "truncated": truncated,
                    "positives": positives, "negatives": negatives})
    return out


# ------------------------------------------------------------------------------------------ experts
def test_catcher_controller_catches_almost_every_fruit(tasks):
    # measured over 100 episodes (seeds 0..99): mean 29.16, min 28, no fruit missed
    episodes = play(make_env(tasks["catcher"]), catcher_controller, 20, seed=0)
    returns = [e["return"] for e in episodes]
    assert np.mean(returns) >= 25 and min(returns) >= 20
    assert sum(e["negatives"] for e in episodes) <= 2
    assert all(e["truncated"] and e["steps"] == 1000 for e in episodes)


def test_catcher_controller_steers_the_paddle_centre():
    # obs: player_x (paddle centre), player_vel, fruit_x (centre), fruit_y
    assert catcher_controller(np.array([30.0, 0.0, 30.0, 10.0])) == Catcher.ACTION_NOOP
    assert catcher_controller(np.array([30.0, 0.0, 31.0, 10.0])) == Catcher.ACTION_RIGHT
    assert catcher_controller(np.array([30.0, 5.0, 24.0, 10.0])) == Catcher.ACTION_LEFT


def test_flappybird_controller_passes_pipes_without_dying(tasks):
    # measured over 100 episodes of 1000 steps (seeds 0..99, 1000..1099, and 100 chained resets
    # that carry the velocity over): 25 pipes every time, no death
    env = make_env(tasks["flappybird"])
    episodes = play(env, flappybird_controller, 6, seed=0) + play(env, flappybird_controller, 6, seed=500, chain=True)
    returns = [e["return"] for e in episodes]
    assert np.mean(returns) >= 20
    assert sum(e["terminated"] for e in episodes) <= 1


def test_flappybird_controller_is_a_pure_function_of_the_observation(tasks):
    env = make_env(tasks["flappybird"])
    obs, _ = env.reset(seed=3)
    seen = []
    for _ in range(200):
        seen.append(obs.copy())
        obs, _, terminated, truncated, _ = env.step(flappybird_controller(obs))
        assert not (terminated or truncated)
    fresh = FlappyBirdController()
    for o in reversed(seen):  # another instance, another order, float32 as in a demonstration file
        a = fresh(o.astype(np.float32))
        assert a in (FlappyBird.ACTION_FLAP, FlappyBird.ACTION_NOOP) and a == flappybird_controller(o)


def test_flappybird_controller_never_flaps_on_the_ambiguous_thrust_velocity():
    # vel -8 is shown both on a flap's thrust frame and on the frame after it
    obs = np.array([300.0, -8.0, 60.0, 100.0, 200.0, 204.0, 100.0, 200.0])
    assert flappybird_controller(obs) == FlappyBird.ACTION_NOOP


def test_experts_are_registered(tasks):
    for name in ("catcher", "flappybird"):
        assert tasks[name].expert in available(name)
        policy, meta = load_expert(name, tasks[name].expert)
        assert meta == {"kind": "controller", "task": name}
    assert load_expert("catcher", "controller")[0] is catcher_controller
    assert load_expert("flappybird", "controller")[0] is flappybird_controller


# ------------------------------------------------------------------------------- tasks and envs
@pytest.mark.parametrize("name,cls", [("catcher", Catcher), ("flappybird", FlappyBird)])
def test_task_definition_matches_the_environment(tasks, name, cls):
    task = tasks[name]
    env = make_env(task)
    assert isinstance(env, cls)
    assert env.max_steps == task.max_episode_steps == 1000
    assert env.observation_space.shape == (task.obs_dim,)
    assert env.action_space.n == task.n_actions
    assert task.action_names == cls.ACTION_NAMES
    assert task.physics == {} and task.env_kwargs == {}
    assert task.niw_grid == {k: [float(v) for v in vals] for k, vals in PAPER_GRIDS[name].items()}
    assert task.paper_thresholds == PAPER_MAXIMA[name]
    assert task.demo_pairs == {"catcher": 2000, "flappybird": 150}[name]  # paper section 5.1
    assert len(task.feature_labels) == len(task.features) == 3


def test_catcher_physical_action_order(tasks):
    task = tasks["catcher"]
    assert task.action_order == Catcher.PHYSICAL_ORDER
    # left 0 -> rank 0, right 1 -> rank 2, noop 2 -> rank 1
    assert task.physical_rank([0, 1, 2]).tolist() == [0, 2, 1]
    assert tasks["flappybird"].physical_rank([0, 1]).tolist() == [0, 1]


def test_make_env_step_limit_env_kwargs_and_no_physics(tasks):
    task = dataclasses.replace(tasks["catcher"], max_episode_steps=7, env_kwargs={"init_lives": 1})
    env = make_env(task)
    assert env.init_lives == 1
    env.reset(seed=0)
    for _ in range(7):
        _, _, terminated, truncated, _ = env.step(Catcher.ACTION_NOOP)
    assert truncated and not terminated
    fb = make_env(dataclasses.replace(tasks["flappybird"], max_episode_steps=5))
    assert fb.max_steps == 5
    with pytest.raises(ValueError, match="physics"):
        make_env(tasks["catcher"], {"pole_length": 2.0})


def features_of(task, obs):
    return Abstraction(list(task.features), [0.0] * len(task.features), task.projection, task.offset).features(obs)


def test_catcher_features(tasks):
    task = tasks["catcher"]
    assert task.features == ("distance_x", "height_y", "velocity_v")
    # player_x, player_vel, fruit_x, fruit_y -> fruit_x - player_x, fruit_y, player_vel
    obs = np.array([20.0, -1.5, 32.0, 40.0])
    assert features_of(task, obs).tolist() == [12.0, 40.0, -1.5]


def test_flappybird_features(tasks):
    task = tasks["flappybird"]
    assert task.features == ("distance_y", "distance_x", "velocity_v")
    # player_y - next_pipe_bottom_y, next_pipe_dist_to_player, player_vel
    obs = np.array([150.0, -3.0, 60.0, 100.0, 200.0, 204.0, 50.0, 150.0])
    assert features_of(task, obs).tolist() == [-50.0, 60.0, -3.0]


# --------------------------------------------------------------------------------- NIW on demos
@pytest.mark.parametrize("name", ["catcher", "flappybird"])
def test_niw_on_demonstrations(tasks, name):
    task = tasks[name]
    policy, meta = load_expert(name, task.expert)
    demos = collect(policy, make_env(task), task.demo_pairs, 0, {"task": name, "expert_info": meta})
    assert len(demos) == task.demo_pairs and demos.obs.shape == (task.demo_pairs, task.obs_dim)
    assert not demos.terminated.any()  # the expert does not die (nor lose a life's last fruit)
    table = niw_search(features_of(task, demos.obs), task.physical_rank(demos.actions), task.niw_grid,
                       list(task.features), task.n_actions, dict(zip(task.features, task.feature_labels)))
    assert [row.feature for row in table.rows] == list(task.features)
    assert [row.label for row in table.rows] == list(task.feature_labels)
    for row in table.rows:
        assert list(row.deltas) == PAPER_GRIDS[name][row.feature]
        assert all(np.isfinite(s) and s >= 0 for s in row.scores)
        assert table.thresholds[row.feature] in PAPER_GRIDS[name][row.feature]
    assert len(table.to_text().splitlines()) == 2 * len(task.features)


def test_catcher_demonstrations_say_move_towards_the_fruit(tasks):
    task = tasks["catcher"]
    demos = collect(catcher_controller, make_env(task), task.demo_pairs, 0, {})
    dx = features_of(task, demos.obs)[:, 0]
    assert set(demos.actions[dx >= 7].tolist()) == {Catcher.ACTION_RIGHT}
    assert set(demos.actions[dx <= -7].tolist()) == {Catcher.ACTION_LEFT}


def test_normal_suite_has_the_ple_settings():
    suite = load_suite("normal")
    by_task = {s.task: s for s in suite.settings}
    assert by_task["catcher"].figure == "Figure 7(b)"
    assert by_task["flappybird"].figure == "Figure 7(c)"
    assert by_task["catcher"].physics == {} and by_task["flappybird"].physics == {}
