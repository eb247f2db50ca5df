"""Claim x condition -> verdict (suites.analysis.claims.condition_table), on synthetic per-seed tables
whose effects are known: the conditions come from the settings, each claim is tested in each one
where its arms ran, a change from the defaults' verdict is flagged."""

import numpy as np
import pandas as pd
import pytest

from suites.analysis.claims import condition_table as ct
from suites.definition.claims import load_claims
from suites.definition.registry import load_methods, load_tasks

METRICS = ("jump_start", "final", "auc", "final_eval", "eval_after_200")


def row(setting, method, seed, level, rng, episodes=1000):
    return {"setting": setting, "method": method, "seed": seed, "episodes": episodes, "episodes_to_solved": np.nan,
            **{m: level + rng.normal(0, 3) for m in METRICS}}


def settings():
    return [{"name": "cartpole", "task": "cartpole", "episodes": 1000, "demo_protocol": "sampled"},
            {"name": "cartpole_greedy", "task": "cartpole", "episodes": 1000, "demo_protocol": "greedy"},
            {"name": "cartpole_v0", "task": "cartpole_v0", "episodes": 1000, "demo_protocol": "sampled"},
            {"name": "sparse_T25", "task": "cartpole", "episodes": 1000, "sparse_T": 25, "demo_protocol": "sampled"}]


def per_seed(rng):
    """PPO at 200 everywhere (80 on v0); the switch 150 above it with sampled demonstrations, 150 below
    with greedy ones, 60 above on v0, and far above in the sparse setting (not a condition)."""
    rows = []
    for seed in range(8):
        for name, ppo, switch in (("cartpole", 200, 350), ("cartpole_greedy", 200, 50), ("cartpole_v0", 80, 140),
                                  ("sparse_T25", 20, 400)):
            rows += [row(name, "ppo", seed, ppo, rng), row(name, "rlbnk_switch", seed, switch, rng)]
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def registry():
    return load_tasks(), load_methods(), load_claims()


def test_each_claim_is_tested_alone_in_each_condition_and_a_change_is_flagged(registry):
    tasks, methods, claims = registry
    rows = ct.verdicts(per_seed(np.random.default_rng(0)), settings(), claims, tasks, methods, run="r")
    frame = ct.table(rows, ct.defaults_of(tasks, methods, 1000))
    final = frame[frame["claim"] == "fig7-cartpole-switch-final"].set_index("condition")
    assert set(final.index) == {"defaults", "greedy demonstrations", "200-step episodes"}  # no sparse setting
    assert final.loc["defaults", "verdict"] == "reproduced" and final.loc["defaults", "estimate"] == pytest.approx(
        150, abs=5)
    assert final.loc["greedy demonstrations", "verdict"] == "not reproduced"
    assert final.loc["greedy demonstrations", "changes"] == True  # noqa: E712
    assert pd.isna(final.loc["defaults", "changes"]) and (final["against"] == "defaults").all()
    assert final.loc["200-step episodes", "verdict"] == "reproduced"
    assert (final["seeds"] == 8).all() and (final["run"] == "r").all()
    # a claim whose arms did not run (DQfD, RLBNK-concat) has no row
    assert not {"fig7-cartpole-dqfd-over-concat", "fig7-cartpole-concat-final"} & set(frame["claim"])
    text = ct.markdown(frame)
    assert "| greedy demonstrations |" in text and "**NOT reproduced" in text and "`switch-final`" in text


def test_a_condition_at_another_budget_is_held_against_the_defaults_at_that_budget(registry):
    tasks, methods, claims = registry
    rng = np.random.default_rng(3)
    short = [{"name": "sens", "task": "cartpole", "episodes": 300, "demo_protocol": "sampled"},
             {"name": "sens-greedy", "task": "cartpole", "episodes": 300, "demo_protocol": "greedy"}]
    # at 300 episodes the switch is 150 below PPO with either protocol: the protocol changes nothing there
    data = pd.DataFrame([row(name, m, s, lvl, rng, episodes=300) for s in range(8) for name in ("sens", "sens-greedy")
                         for m, lvl in (("ppo", 200), ("rlbnk_switch", 50))])
    rows = ct.verdicts(per_seed(np.random.default_rng(0)), settings(), claims, tasks, methods, run="main")
    rows += ct.verdicts(data, short, claims, tasks, methods, run="sens")
    frame = ct.table(rows, ct.defaults_of(tasks, methods, 1000))
    final = frame[frame["claim"] == "fig7-cartpole-switch-final"].set_index("condition")
    assert final.loc["300 episodes", "against"] == "defaults" and final.loc["300 episodes", "changes"] == True  # noqa
    assert final.loc["300 episodes, greedy demonstrations", "against"] == "300 episodes"
    assert final.loc["300 episodes, greedy demonstrations", "changes"] == False  # noqa: E712
    assert "| 300 episodes, greedy demonstrations | 300 episodes |" in ct.markdown(frame)


def test_the_200_step_copy_rescales_the_margin(registry):
    tasks, methods, claims = registry
    rng = np.random.default_rng(1)
    # +15 on v0: above its margin (25 x 200/500 = 10), below the v1 margin of 25
    data = pd.DataFrame([row("cartpole_v0", m, s, lvl, rng) for s in range(8) for m, lvl in
                         (("ppo", 100), ("rlbnk_switch", 115))])
    rows = ct.verdicts(data, settings()[2:3], claims, tasks, methods)
    final = next(r for r in rows if r["claim"] == "fig7-cartpole-switch-final")
    assert final["episode_limit"] == 200 and final["verdict"] == "reproduced"


def test_a_condition_names_what_differs_from_the_defaults_and_the_budget_comes_from_the_records(registry):
    tasks, methods, _ = registry
    defaults = ct.defaults_of(tasks, methods, 1000)
    assert defaults["demo_protocol"] == tasks["cartpole"].demo_protocol and defaults["thresholds"] == "niw"
    assert ct.label(defaults, defaults) == "defaults"
    assert ct.label(dict(defaults, budget=300, thresholds="paper", switch_threshold=0.6), defaults) == (
        "300 episodes, Table 2 thresholds, Lambda 0.6")
    # PPO depends on no demonstration field: its conditions leave them out
    ppo = ct.arm_conditions({"episodes": 300, "demo_protocol": "greedy"}, methods["ppo"], tasks["cartpole"])
    assert ppo["demo_protocol"] is None and ppo["budget"] == 300
    # a run of --episodes 100 over settings of 1000: the records say 100
    data = per_seed(np.random.default_rng(2))
    data = data[data["setting"] == "cartpole"].assign(episodes=100)
    table = ct.arms(data, settings(), tasks, methods)
    assert set(table["budget"]) == {100}
    # a manifest from before protocols (no demo_protocol key) ran the greedy expert
    old = ct.arm_conditions({"episodes": 1000}, methods["rlbnk_switch"], tasks["cartpole"])
    assert old["demo_protocol"] == "greedy"


def test_only_normal_reward_cartpole_settings_are_conditions(registry):
    tasks = registry[0]
    plain = {"name": "c", "task": "cartpole", "physics": {"cart_mass": 1.0, "pole_length": 1.0},
             "source_physics": {"cart_mass": 1.0, "pole_length": 1.0}, "noise": [], "sparse_T": None}
    assert ct.is_plain(plain, tasks["cartpole"]) and ct.is_plain(dict(plain, task="cartpole_v0"), tasks["cartpole_v0"])
    assert not ct.is_plain(dict(plain, sparse_T=25), tasks["cartpole"])
    assert not ct.is_plain(dict(plain, noise=[{"kind": "gaussian"}]), tasks["cartpole"])
    assert not ct.is_plain(dict(plain, physics={"cart_mass": 2.0, "pole_length": 1.0}), tasks["cartpole"])
    assert not ct.is_plain(plain, tasks["catcher"])
