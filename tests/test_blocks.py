"""Blocks of seeds: how the runner groups trials, what a block is called, what it costs, and comparing
two runs' learning."""

import numpy as np
import pandas as pd
import pytest

from suites.analysis.compare import compare_runs
from suites.definition.registry import load_suite
from suites.execution.estimate.cost import estimate_seconds, rate
from suites import learners
from suites.execution.plan import MAX_BLOCK, blocks, plan
from suites.execution.progress import eta_seconds
from suites.execution.trial import block_id
from suites.execution.estimate import rates
from suites.store import runs


@pytest.fixture
def table_rates(monkeypatch, tmp_path):
    """The fallback table's rates, whatever CPU this is: a split follows the costs it is given, and a
    machine's own calibration (or another CPU's published timings) gives other costs."""
    fixed = rates.load(cache_dir=tmp_path, published=tmp_path, cpu="no published run")
    monkeypatch.setattr(rates, "current", lambda cache_dir=None: fixed)
    return fixed


def test_block_sizes_fill_the_cpus_and_are_capped(table_rates):
    the_plan = plan(load_suite("normal"), seeds=20)
    ppo = [t for t in the_plan.trials if t.setting.name == "cartpole" and t.method.name == "ppo"]
    assert [len(g) for g in blocks(ppo, cpus=1)] == [MAX_BLOCK, MAX_BLOCK]  # one CPU: the largest blocks
    assert len(blocks(ppo, cpus=4)) == 4  # four CPUs: no CPU idles while two long blocks run
    assert [len(g) for g in blocks(ppo[:1], cpus=8)] == [1]


def test_blocks_group_one_setting_and_method_in_near_equal_sizes(table_rates):
    the_plan = plan(load_suite("sparse_reward"), seeds=13)
    groups = blocks(the_plan.trials, cpus=2)
    assert sum(map(len, groups)) == len(the_plan.trials)
    for group in groups:
        assert len({(t.setting.name, t.method.name) for t in group}) == 1
    sizes = sorted({len(g) for g in groups})
    assert sizes == [6, 7]  # 13 seeds in blocks of at most 10: 7 + 6, not 10 + 3
    assert {len(g) for g in blocks(the_plan.trials, cpus=2, seeds_per_trial=1)} == {1}
    # resume: the unfinished seeds regroup (a seed's records do not depend on its block)
    left = [t for t in the_plan.trials if t.seed % 3 == 0]
    assert all([t.seed for t in g] == [0, 3, 6, 9, 12] for g in blocks(left, cpus=2))


def test_block_names():
    assert block_id("cartpole", "ppo", [0, 1, 2, 3, 4]) == "cartpole__ppo__seeds0-4"
    assert block_id("cartpole", "ppo", [3, 7, 8, 9]) == "cartpole__ppo__seeds3,7-9"
    assert block_id("cartpole", "ppo", [2]) == "cartpole__ppo__seeds2"


def test_a_smoke_plan_caps_bc_s_fit_and_dqfd_s_updates():
    """Every setting and method still runs; what a smoke trial spends outside its episodes is capped."""
    full, smoke = plan(load_suite("normal")), plan(load_suite("normal"), smoke=True)
    by = {(t.setting.name, t.method.name): t for t in smoke.trials}
    assert set(by) == {(t.setting.name, t.method.name) for t in full.trials}
    for (setting, method), t in by.items():
        if method == "dqfd":
            dqfd = learners.get("dqfd")
            assert t.episodes == dqfd.smoke_episodes == 4 and t.params["pretrain_steps"] == dqfd.smoke_caps["pretrain_steps"]
        else:
            assert t.episodes == load_suite("normal").smoke_episodes
        if method == "bc":
            assert t.params["max_epochs"] == learners.get("bc").smoke_caps["max_epochs"] == 25
    assert all("max_epochs" not in t.params and "pretrain_steps" not in t.params for t in full.trials)
    # episodes asked for are what every learner gets, DQfD too
    assert {t.episodes for t in plan(load_suite("normal"), episodes=7, smoke=True).trials} == {7}


def test_cost_grows_with_seeds_and_uses_the_measured_rates():
    the_plan = plan(load_suite("normal"), seeds=10)
    ppo = [t for t in the_plan.trials if t.setting.name == "cartpole" and t.method.name == "ppo"]
    one, ten = estimate_seconds(ppo[:1]), estimate_seconds(ppo)
    assert 0 < one < ten < 10 * one  # batching makes ten seeds cheaper than ten blocks of one
    assert rate("ppo", 10) > rate("ppo", 1) and rate("dqfd", 1) < rate("ppo", 1)


def fake_run(path, shift, draw, seeds=8, episodes=60):
    rng = np.random.default_rng(draw)
    rows = []
    for seed in range(seeds):
        curve = np.linspace(20, 200, episodes) + shift + rng.normal(0, 5, episodes)
        for e, r in enumerate(curve, start=1):
            rows.append({"suite": "s", "setting": "cartpole", "method": "ppo", "seed": seed, "phase": "train",
                         "episode": e, "env_steps": e * 100, "length": 100, "true_return": float(r),
                         "agent_return": float(r), "knowledge_share": 0.0, "wall_time": e * 0.1})
    path.mkdir()
    pd.DataFrame(rows, columns=runs.COLUMNS).to_parquet(path / "records.parquet")
    return path


def test_the_eta_scales_estimates_by_finished_blocks_and_counts_the_work_in_flight():
    cost = {"a": 10.0, "b": 10.0, "c": 10.0, "d": 10.0}
    # nothing finished: the estimates as they are, over 2 CPUs
    assert eta_seconds(cost, {}, {"a": 0.0, "b": 0.0}, now=4.0, slots=2) == pytest.approx((6 + 6 + 20) / 2)
    # "a" took twice its estimate: so will the others; "b" has run 15 of its 20 s
    assert eta_seconds(cost, {"a": 20.0}, {"b": 5.0}, now=20.0, slots=2) == pytest.approx((5 + 40) / 2)
    # a block in flight that needs longer than the rest spread over the CPUs sets the ETA
    assert eta_seconds({"a": 10.0, "b": 100.0}, {"a": 10.0}, {"b": 0.0}, now=10.0, slots=2) == pytest.approx(90)
    assert eta_seconds(cost, dict.fromkeys(cost, 12.0), {}, now=50.0, slots=2) == 0.0


def test_compare_finds_a_shift_and_not_noise(tmp_path):
    a, same, shifted = fake_run(tmp_path / "a", 0, 1), fake_run(tmp_path / "b", 0, 2), fake_run(tmp_path / "c", 60, 3)
    close = compare_runs(a, same).set_index("metric")
    far = compare_runs(a, shifted).set_index("metric")
    assert close.loc["final", "p_welch"] > 0.05 and close.loc["auc", "p_mann_whitney"] > 0.05
    assert far.loc["final", "p_welch"] < 1e-6 and far.loc["final", "diff"] == pytest.approx(-60, abs=3)
    assert far.loc["auc", "ci_low"] < -55 < far.loc["auc", "ci_high"] + 10
