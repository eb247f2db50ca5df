"""How the demonstrations are collected (``demo_protocol``): each protocol does what it says, the greedy
one keeps the files of before, and the study's distance to the paper's NIW tables means what it says."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from suites.definition.registry import DefinitionError, load_suite, load_tasks
from suites.execution.artifacts import build_demos, demo_expectation
from suites.execution.demos import SHORT_EPISODE, SampledExpert
from suites.execution.protocol_study import distances
from suites.experts import load_expert
from suites.store import demos as demo_files

quiet = {"log": lambda *_: None}


def built(tmp_path, protocol, task="cartpole", **kw):
    tasks = load_tasks()
    return demo_files.load(build_demos(tasks[task], tasks[task].physics, tmp_path, protocol=protocol, **kw, **quiet))


def test_a_sampled_expert_draws_from_its_policy_and_a_controller_acts_as_always():
    expert, _ = load_expert("cartpole", "ppo")
    obs = np.array([0.0, 0.3, 0.02, -0.2], dtype=np.float32)
    z = expert.net(obs)
    p1 = float(np.exp(z[1]) / np.exp(z).sum())
    assert 0.05 < p1 < 0.95  # a state where the policy is not sure
    sampler = SampledExpert(expert, 3)
    actions = np.array([sampler(obs) for _ in range(20_000)])
    assert abs(actions.mean() - p1) < 0.01
    again = SampledExpert(expert, 3)
    assert np.array_equal([again(obs) for _ in range(200)], actions[:200])  # reproducible from its seed
    controller, _ = load_expert("cartpole", "controller")
    assert all(SampledExpert(controller, 0)(o) == controller(o) for o in np.random.default_rng(0).normal(size=(50, 4)))


def test_each_protocol_collects_what_it_says(tmp_path):
    greedy, sampled, short = (built(tmp_path, p) for p in ("greedy", "sampled", "short"))
    for d in (greedy, sampled, short):
        assert len(d) == 2000
    assert not np.array_equal(sampled.actions, greedy.actions) and sampled.obs[0].tolist() == greedy.obs[0].tolist()
    ends = np.flatnonzero(short.terminated | short.truncated)
    lengths = np.diff(np.r_[-1, ends])
    assert lengths.max() <= SHORT_EPISODE and len(ends) >= 2000 // SHORT_EPISODE
    assert greedy.meta["episodes_completed"] == 4  # the perfect expert: 4 episodes of 500 steps
    assert "protocol" not in greedy.meta and sampled.meta["protocol"] == "sampled"


def test_the_greedy_demonstrations_keep_their_file_of_before(tmp_path):
    """The greedy protocol adds nothing to what names the file, so earlier runs' artifacts stay valid."""
    task = load_tasks()["cartpole"]
    assert demo_expectation(task, task.physics, "ppo", 2000) == demo_expectation(task, task.physics, "ppo", 2000,
                                                                                   protocol="greedy")
    assert "protocol" not in demo_expectation(task, task.physics, "ppo", 2000, protocol="greedy")


def test_training_demonstrations_are_the_last_consecutive_steps_of_a_ppo_run(tmp_path):
    task = dataclasses.replace(load_tasks()["cartpole"], demo_training_episodes=30)  # a short PPO run
    d = demo_files.load(build_demos(task, task.physics, tmp_path, n_pairs=500, protocol="training", **quiet))
    assert len(d) == 500 and d.meta["training_episodes"] == 30 and d.meta["protocol"] == "training"
    inside = ~(d.terminated | d.truncated)[:-1]
    assert np.array_equal(d.next_obs[:-1][inside], d.obs[1:][inside])  # consecutive within episodes
    assert d.meta["expert_return_mean"] < 200  # a PPO after 30 episodes, not the expert


def test_a_setting_names_a_protocol_and_a_suite_can_cross_them(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('description = "t"\nseeds = 1\nmethods = ["knowledge"]\n[[settings]]\nname = "s"\ntask = "cartpole"\n'
                 'episodes = 5\ncross = { demo_protocol = ["greedy", "short"] }\n')
    suite = load_suite("s", f)
    assert sorted(s.demo_protocol for s in suite.settings) == ["greedy", "short"]
    f.write_text('description = "t"\nseeds = 1\nmethods = ["knowledge"]\n[[settings]]\nname = "s"\ntask = "cartpole"\n'
                 'episodes = 5\ndemo_protocol = "mixture"\n')
    with pytest.raises(DefinitionError, match="demo_protocol.*greedy, sampled, short, training"):
        load_suite("s", f)


def test_the_distance_to_the_paper_compares_shapes():
    def frame(ours, paper):
        rows = []
        for feature, (o, p) in enumerate(zip(ours, paper)):
            for k, (a, b) in enumerate(zip(o, p)):
                rows.append({"task": "t", "protocol": "x", "epsilon": 0.0, "pairs": 1, "seed": 0, "feature": f"f{feature}",
                             "delta": k, "niw": a, "paper_niw": b, "chosen": k == int(np.argmax(o)),
                             "paper_chosen": k == int(np.argmax(p))})
        return pd.DataFrame(rows)

    same = distances(frame([[0.1, 0.2, 0.3]], [[0.3, 0.6, 0.9]])).iloc[0]  # one third of the paper's scale
    assert same.distance == pytest.approx(0.0) and same.agree == 1
    apart = distances(frame([[1.0, 0.0]], [[0.0, 1.0]])).iloc[0]
    assert apart.distance == pytest.approx(1.0) and apart.agree == 0
    flat = distances(frame([[0.0, 0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0, 1.0]])).iloc[0]  # no sample left Small
    assert flat.distance == pytest.approx(0.75)


def test_a_verdict_names_the_demonstrations_budget_and_episode_limit_it_rests_on():
    from suites.analysis.claims.conditions import conditions
    from suites.definition.registry import load_methods

    tasks, methods = load_tasks(), load_methods()
    settings = [{"name": "cartpole", "task": "cartpole", "episodes": 1000},  # a run from before protocols
                {"name": "v0", "task": "cartpole_v0", "episodes": 300, "demo_protocol": "sampled", "demo_pairs": 500}]
    manifest = {"suite": {"settings": settings}}
    line = conditions(["cartpole"], ["rlbnk_switch", "ppo"], manifest, tasks, methods)
    assert line.startswith("cartpole: demonstrations greedy, ppo expert, 2000 pairs; episode limit 500 steps; "
                           "budget 1000 episodes")
    assert "rlbnk_switch: mle estimator, niw thresholds, Lambda 0.8" in line
    v0 = conditions(["v0"], ["ppo", "dqfd"], manifest, tasks, methods)
    assert v0 == "v0: demonstrations sampled, ppo expert, 500 pairs; episode limit 200 steps; budget 300 episodes"
    assert "demonstrations" not in conditions(["v0"], ["ppo"], manifest, tasks, methods)  # PPO uses none
