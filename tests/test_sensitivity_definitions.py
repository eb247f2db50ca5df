"""Suite fields of the sensitivity study: `cross` tables, demonstration options, per-setting Lambda and
thresholds, observation scaling, task variants; and what they do to the plan and the artifacts."""

import textwrap

import numpy as np
import pytest

from suites.definition.registry import DefinitionError, load_methods, load_suite, load_tasks
from suites.execution.artifacts import DEMO_SEED, build_demos, demo_seed
from suites.experts.noisy import NoisyExpert
from suites.execution.plan import blocks, plan
from suites.store import demos as demo_files

BASE = """
description = "test"
seeds = 3
[[settings]]
name = "s"
task = "cartpole"
episodes = 10
methods = {methods}
{extra}
"""


def suite(tmp_path, extra="", methods='["ppo", "rlbnk_switch", "rlbnk_concat", "bc"]'):
    path = tmp_path / "x.toml"
    path.write_text(textwrap.dedent(BASE.format(methods=methods, extra=extra)))
    return load_suite("x", path)


def error_of(tmp_path, extra):
    with pytest.raises(DefinitionError) as info:
        suite(tmp_path, extra)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_cross_expands_into_named_settings_with_their_factors(tmp_path):
    s = suite(tmp_path, 'cross = { expert = ["ppo", "controller"], demo_pairs = [150, 500] }')
    names = [x.name for x in s.settings]
    assert names == ["s-expertppo-pairs150", "s-expertppo-pairs500", "s-expertcontroller-pairs150",
                     "s-expertcontroller-pairs500"]
    last = s.settings[-1]
    assert (last.expert, last.demo_pairs, last.factors) == ("controller", 500, {"expert": "controller", "demo_pairs": 500})


@pytest.mark.parametrize("extra, expect", [
    ('cross = { speed = [1] }', "field 'settings[0].cross.speed': unknown field; allowed: expert"),
    ('cross = { demo_pairs = [] }', "field 'settings[0].cross.demo_pairs': must be a non-empty list"),
    ('demo_pairs = 5\ncross = { demo_pairs = [1] }', "is also set in the setting itself"),
    ('cross = { demo_pairs = [0] }', "field 'settings[0].demo_pairs': must be >= 1, got 0"),
    ('expert = "oracle"', "field 'settings[0].expert': 'oracle' is not allowed; allowed: controller, ppo"),
    ('expert_epsilon = 1.0', "field 'settings[0].expert_epsilon': must be in [0, 1), got 1.0"),
    ('demos = "each"', "field 'settings[0].demos': 'each' is not allowed; allowed: shared, per_seed"),
    ('obs_norm = "running"', "field 'settings[0].obs_norm': 'running' is not allowed; allowed: none, ranges"),
    ('knowledge_thresholds = "table"', "'table' is not allowed; allowed: niw, paper"),
])
def test_bad_sensitivity_fields_name_the_field(tmp_path, extra, expect):
    assert expect in error_of(tmp_path, extra)


def test_setting_lambda_and_thresholds_reach_the_methods_that_use_them(tmp_path):
    s = suite(tmp_path, 'switch_threshold = 0.6\nknowledge_thresholds = "paper"')
    by = {t.method.name: t.method for t in plan(s).trials}
    shipped = load_methods()
    assert by["rlbnk_switch"].threshold == 0.6 and by["rlbnk_switch"].thresholds == "paper"
    assert by["rlbnk_concat"].thresholds == "paper" and by["rlbnk_concat"].threshold == shipped["rlbnk_concat"].threshold
    assert by["ppo"] == shipped["ppo"] and by["bc"] == shipped["bc"]  # no knowledge: unchanged


def test_per_seed_demonstrations_share_blocks_except_dqfds(tmp_path):
    s = suite(tmp_path, 'demos = "per_seed"', methods='["ppo", "rlbnk_switch", "rlbnk_concat", "bc", "knowledge", "dqfd"]')
    groups = blocks(plan(s).trials, cpus=1)
    sizes = {g[0].method.name: {len(x) for x in groups if x[0].method.name == g[0].method.name} for g in groups}
    # one knowledge module or BC policy per seed inside a block (rlbnk.knowledge.SeedKnowledge)
    assert sizes["rlbnk_switch"] == sizes["rlbnk_concat"] == sizes["bc"] == sizes["knowledge"] == sizes["ppo"] == {3}
    assert sizes["dqfd"] == {1}  # its replay holds one demonstration set


def test_demonstration_seeds_are_apart_from_the_shared_one():
    assert len({demo_seed(s) for s in range(100)} | {DEMO_SEED}) == 101
    assert min(demo_seed(s) for s in range(100)) > 1_100_000  # above the checkpoint seeds of 9_000 trial seeds


def test_noisy_expert_acts_at_random_at_its_rate_and_is_reproducible():
    obs = np.zeros(4, dtype=np.float32)
    expert = NoisyExpert(lambda o: 1, n_actions=2, epsilon=0.3, seed=5)
    actions = np.array([expert(obs) for _ in range(20_000)])
    assert abs((actions == 0).mean() - 0.15) < 0.01  # random half the time it explores
    again = NoisyExpert(lambda o: 1, n_actions=2, epsilon=0.3, seed=5)
    assert (np.array([again(obs) for _ in range(20_000)]) == actions).all()


def test_demonstration_options_change_the_files_and_their_metadata(tmp_path):
    task = load_tasks()["cartpole"]
    plain = build_demos(task, task.physics, tmp_path, n_pairs=300, log=lambda *_: None)
    noisy = build_demos(task, task.physics, tmp_path, n_pairs=300, epsilon=0.3, log=lambda *_: None)
    other = build_demos(task, task.physics, tmp_path, n_pairs=300, expert="controller", seed=demo_seed(2),
                        log=lambda *_: None)
    assert len({plain, noisy, other}) == 3
    a, b, c = (demo_files.load(p) for p in (plain, noisy, other))
    assert "expert_epsilon" not in a.meta and b.meta["expert_epsilon"] == 0.3
    assert c.meta["expert"] == "controller" and c.meta["seed"] == demo_seed(2)
    assert (a.obs[0] == b.obs[0]).all() and not (a.actions == b.actions).all()  # same start, other actions
    assert build_demos(task, task.physics, tmp_path, n_pairs=300, log=lambda *_: None) == plain  # reused


def test_a_task_variant_takes_its_base_fields(tmp_path):
    tasks = load_tasks()
    v0, v1 = tasks["cartpole_v0"], tasks["cartpole"]
    assert (v0.max_episode_steps, v0.solved_return, v0.variant_of) == (200, 195, "cartpole")
    assert (v0.features, v0.niw_grid, v0.expert, v0.obs_low) == (v1.features, v1.niw_grid, v1.expert, v1.obs_low)
    bad = tmp_path / "tasks.toml"
    bad.write_text((load_tasks.__defaults__[0]).read_text() + '\n[twice]\nvariant_of = "cartpole_v0"\n')
    with pytest.raises(DefinitionError, match="field 'twice.variant_of': 'cartpole_v0' is not allowed"):
        load_tasks(bad)


def test_observation_ranges_are_checked(tmp_path):
    path = tmp_path / "tasks.toml"
    text = (load_tasks.__defaults__[0]).read_text()
    path.write_text(text.replace("obs_high = [2.4, 3.0, 0.2095, 3.5]", "obs_high = [2.4, -3.0, 0.2095, 3.5]"))
    with pytest.raises(DefinitionError, match="field 'cartpole.obs_high': must be finite and above obs_low, not at index 1"):
        load_tasks(path)


def test_the_cost_estimate_counts_fitting_bc_on_the_demonstrations(tmp_path):
    from suites.execution.estimate import rates
    from suites.execution.estimate.cost import estimate_seconds

    small = [t for t in plan(suite(tmp_path, "demo_pairs = 150", '["bc"]')).trials]
    large = [t for t in plan(suite(tmp_path, "demo_pairs = 10000", '["bc"]')).trials]
    # 3 seeds x (10000 - 150) pairs x BC's measured fit per pair (suites.execution.estimate.rates)
    fit = rates.current().fit["bc"]
    assert fit > 0 and estimate_seconds(large) - estimate_seconds(small) == pytest.approx(3 * 9850 * fit)
