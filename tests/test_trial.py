"""A trial run directly (no Ray): records, determinism, failure files."""

import json

import numpy as np
import pandas as pd
import pytest

from suites.definition import protocol
from suites.store import phases
from suites.store import runs as results
from suites.store.knowledge import ArtifactError
from suites.definition.registry import load_suite
from suites.execution.plan import artifact_key, plan
from suites.execution.runner import prepare_artifacts
from suites.execution.trial import block_id, make_spec, run_trial


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    the_plan = plan(load_suite("normal"), seeds=1, episodes=15, smoke=True)
    artifacts = prepare_artifacts(the_plan, run_dir, log=lambda *_: None)
    return run_dir, the_plan, artifacts


def spec_for(prepared, method, run_dir=None, seeds=(0,)):
    base_dir, the_plan, artifacts = prepared
    t = next(t for t in the_plan.trials if t.method.name == method)
    return make_spec(run_dir or base_dir, "normal", t.setting, t.method, list(seeds), t.episodes, t.params,
                     *artifacts[artifact_key(t)])


def seed_file(run_dir, spec, seed=None):
    """The records file of one seed of a block (its first seed by default)."""
    seed = spec["seeds"][0] if seed is None else seed
    return run_dir / "trials" / f"{spec['members'][str(seed)]}.parquet"


@pytest.mark.parametrize("method", ["ppo", "rlbnk_switch", "rlbnk_concat", "expert", "knowledge"])
def test_trial_writes_tidy_records(prepared, method):
    spec = spec_for(prepared, method)
    summary = run_trial(spec)
    records = pd.read_parquet(seed_file(prepared[0], spec))
    assert list(records.columns) == results.COLUMNS
    assert (records["method"] == method).all() and (records["setting"] == "cartpole").all()
    checkpoints = phases.checkpoint_rows(records, "cartpole")
    frame = records.drop(checkpoints.index)  # the trial's own episodes: training, or a fixed policy's evaluation
    assert (frame["after_episode"] == 0).all()
    assert frame["episode"].tolist() == list(range(1, len(frame) + 1))
    assert np.all(np.diff(frame["env_steps"]) == frame["length"].iloc[1:].to_numpy())
    assert summary["episodes"] == len(frame)
    if method in ("expert", "knowledge"):
        assert checkpoints.empty  # nothing trains, so nothing is evaluated at checkpoints
    else:  # 15 training episodes: one checkpoint, after the last
        assert (checkpoints["after_episode"] == 15).all()
        assert checkpoints["episode"].tolist() == list(range(1, protocol.EVAL_EPISODES + 1))
        assert (checkpoints["env_steps"] == frame["env_steps"].iloc[-1]).all()
        assert (checkpoints["true_return"] == checkpoints["agent_return"]).all()
    if method == "rlbnk_switch":
        assert frame["knowledge_share"].between(0, 1).all() and frame["knowledge_share"].max() > 0
    if method == "knowledge":
        assert (frame["knowledge_share"] == 1.0).all() and (frame["phase"] == "eval").all()
    if method in ("ppo", "rlbnk_concat"):
        assert (frame["knowledge_share"] == 0.0).all() and (frame["phase"] == "train").all()
    # normal reward: what the agent saw is the task's reward
    assert (frame["true_return"] == frame["agent_return"]).all()
    # the worker's info: the seconds before the learner's clock started, which the estimate adds to it
    info = json.loads(seed_file(prepared[0], spec).with_suffix(".json").read_text())
    assert info["block"] == spec["trial_id"] and info["set_up_s"] > 0


def test_same_seed_gives_identical_records(prepared, tmp_path):
    frames = []
    for name in ("a", "b"):
        spec = spec_for(prepared, "rlbnk_switch", run_dir=tmp_path / name)
        run_trial(spec)
        frames.append(pd.read_parquet(seed_file(tmp_path / name, spec)))
    keep = [c for c in results.COLUMNS if c not in results.WALL_TIME_COLUMNS]
    assert len(phases.checkpoint_rows(frames[0], "cartpole")) == protocol.EVAL_EPISODES  # greedy ones included
    pd.testing.assert_frame_equal(frames[0][keep], frames[1][keep])


def test_failing_trial_writes_its_error_and_raises(prepared, tmp_path):
    spec = spec_for(prepared, "rlbnk_switch", run_dir=tmp_path)
    spec["knowledge_path"] = str(tmp_path / "missing.json")
    with pytest.raises(ArtifactError):
        run_trial(spec)
    with pytest.raises(ArtifactError):
        run_trial(spec)  # a retry appends its own traceback
    error = seed_file(tmp_path, spec).with_suffix(".error").read_text()
    assert "ArtifactError" in error and "--- attempt 1" in error and "--- attempt 2" in error
    assert not seed_file(tmp_path, spec).exists()


def planned(suite, run_dir, setting=None, method=None, seeds=(0,)):
    the_plan = plan(load_suite(suite), seeds=1, smoke=True)
    artifacts = prepare_artifacts(the_plan, run_dir, log=lambda *_: None)
    specs = [make_spec(run_dir, suite, t.setting, t.method, list(seeds), t.episodes, t.params,
                       *artifacts[artifact_key(t)], noise_rollouts=t.setting.noise_rollouts)
             for t in the_plan.trials
             if (setting is None or t.setting.name == setting) and (method is None or t.method.name == method)]
    return specs


def test_sparse_setting_keeps_the_true_return(tmp_path):
    spec = planned("sparse_reward", tmp_path, "sparse_T25", "ppo")[0]
    run_trial(spec)
    frame = pd.read_parquet(seed_file(tmp_path, spec))
    assert (frame["agent_return"] <= frame["true_return"]).all()
    # the agent saw only whole windows of 25 rewards of 1
    assert ((frame["agent_return"] % 25) == 0).all()
    assert (frame["agent_return"] == 25 * (frame["length"] // 25)).all()


def test_generalization_learns_in_the_target_with_source_knowledge(tmp_path):
    specs = planned("generalization", tmp_path, "pole_length")
    by_method = {s["method"]["name"]: s for s in specs}
    switch = by_method["rlbnk_switch"]
    assert switch["setting"]["physics"]["pole_length"] == 3.0
    from suites.store.demos import load

    demos = load(switch["demos_path"])
    assert demos.meta["physics"] == {"pole_length": 1.0, "cart_mass": 1.0}  # source MDP


def test_ppo_finetune_pretrains_once_per_seed_and_reuses_it(tmp_path):
    specs = planned("generalization", tmp_path / "run1", method="ppo_finetune")
    assert len(specs) == 2  # pole_length and cart_mass share the source MDP
    cache = tmp_path / "cache"
    for spec in specs:
        spec["cache_dir"] = str(cache)
        run_trial(spec)
    pretrained = list((cache / "pretrained").glob("*.npz"))
    assert len(pretrained) == 1
    stamp = pretrained[0].stat().st_mtime_ns
    again = planned("generalization", tmp_path / "run2", method="ppo_finetune")[0]  # a second run
    again["cache_dir"] = str(cache)
    run_trial(again)
    assert pretrained[0].stat().st_mtime_ns == stamp  # loaded, not trained again
    first = pd.read_parquet(seed_file(tmp_path / "run1", again))
    second = pd.read_parquet(seed_file(tmp_path / "run2", again))
    assert first["true_return"].tolist() == second["true_return"].tolist()


def test_noise_setting_adds_evaluation_rows_per_phi(tmp_path):
    spec = planned("noise", tmp_path, method="rlbnk_concat")[0]
    run_trial(spec)
    frame = pd.read_parquet(seed_file(tmp_path, spec))
    evals = phases.noise_rows(frame, spec["setting"])
    assert sorted(evals["setting"].unique()) == [f"noise_phi{p:.2f}" for p in (0.1, 0.2, 0.3, 0.4, 0.5)]
    assert (evals.groupby("setting").size() == spec["setting"]["noise_rollouts"]).all()
    assert (evals["after_episode"] == spec["episodes"]).all()  # the trained policy: after the last episode
    assert (frame[frame["phase"] == "train"]["setting"] == "noise").all()
    assert len(phases.checkpoint_rows(frame, "noise")) == protocol.EVAL_EPISODES


@pytest.mark.slow
def test_a_failing_trial_is_retried_marked_failed_and_the_others_finish(tmp_path):
    import dataclasses

    from suites.execution.plan import Plan

    from suites.execution.runner import execute

    the_plan = plan(load_suite("normal"), seeds=1, episodes=5, smoke=True)
    good = next(t for t in the_plan.trials if t.method.name == "ppo")
    bad = dataclasses.replace(good, params={**good.params, "eps_clip": float("nan")})  # PPOConfig refuses it
    bad = dataclasses.replace(bad, method=dataclasses.replace(bad.method, name="ppo_broken"))
    broken_plan = Plan(the_plan.suite, the_plan.seeds, True, (good, bad), 5)
    lines = []
    run_dir, failed = execute(broken_plan, tmp_path / "run", num_cpus=2, log=lines.append, retries=1)
    assert failed == [bad.id]
    retry = [line for line in lines if "retry 1/1" in line]
    block = block_id(bad.setting.name, bad.method.name, [bad.seed])
    assert len(retry) == 1 and f"trial {block}: raised ValueError: eps_clip = nan is out of range" in retry[0]
    error = (run_dir / "trials" / f"{bad.id}.error").read_text()
    assert error.count("--- attempt ") == 2 and "eps_clip" in error  # first try + one retry
    assert (run_dir / "trials" / f"{good.id}.parquet").exists()
    manifest = results.read_manifest(run_dir)
    assert manifest["status"] == "finished with failures" and manifest["failed_trials"] == [bad.id]
    assert [(r["trial"], r["retry"]) for r in manifest["retries"]] == [(block, 1)]
    assert manifest["trials"][bad.id]["block"] == block
    assert manifest["retries"][0]["cause"].startswith("raised ValueError: eps_clip")


AUTHORS = {"store_knowledge_steps": True, "knowledge_logprob": "raw", "timeout": "terminal"}  # the authors' method

BLOCK_CASES = [("normal", "cartpole", m, None) for m in ("ppo", "rlbnk_switch", "rlbnk_switch_table2", "rlbnk_concat",
                                                         "dqfd", "expert", "knowledge")]
BLOCK_CASES += [("normal", "cartpole", "bc", {"max_epochs": 25})]  # nine BC fits: short ones suffice here
BLOCK_CASES += [("normal", "cartpole", "rlbnk_switch", AUTHORS), ("normal", "catcher", "rlbnk_switch", None),
                ("sparse_reward", "sparse_T25", "dqfd", None), ("generalization", "pole_length", "ppo_finetune", None),
                ("noise", "noise", "rlbnk_switch", None)]


@pytest.mark.parametrize("suite,setting,method,params", BLOCK_CASES)
def test_a_seeds_records_do_not_depend_on_its_block(suite, setting, method, params, tmp_path, monkeypatch):
    """Seed 3 run alone, in the block {0, 1, 2, 3} and in {3, 7, 8, 9}: byte-identical records (wall
    time aside), for every learner, wrapper and evaluation the trials run (greedy checkpoints every
    5 episodes here, so some fall mid-training, while the other seeds of the block still learn)."""
    monkeypatch.setattr(protocol, "EVAL_EVERY", 5)
    frames = []
    for name, seeds in (("alone", [3]), ("low", [0, 1, 2, 3]), ("high", [3, 7, 8, 9])):
        run_dir = tmp_path / name
        spec = planned(suite, run_dir, setting, method, seeds)[0]
        spec["params"].update(params or {})
        if method == "dqfd":  # one update per env step: 6 episodes still put a checkpoint mid-training
            spec["episodes"] = 6
        spec["cache_dir"] = str(run_dir / "cache")  # PPO-finetune pre-trains its block's seeds together
        summary = run_trial(spec)
        assert summary["seeds"] == len(seeds)
        assert sorted(p.stem for p in (run_dir / "trials").glob("*.parquet")) == sorted(spec["members"].values())
        frames.append(pd.read_parquet(seed_file(run_dir, spec, 3)))
    keep = [c for c in results.COLUMNS if c not in results.WALL_TIME_COLUMNS]
    assert len(frames[0]) > 0 and (frames[0]["seed"] == 3).all()
    checkpoints = phases.checkpoint_rows(frames[0], setting)
    if method not in ("bc", "expert", "knowledge"):  # the comparison covers the greedy evaluations
        assert checkpoints["after_episode"].unique().tolist() == protocol.checkpoints(spec["episodes"])
    else:
        assert checkpoints.empty
    for other in frames[1:]:
        pd.testing.assert_frame_equal(other[keep], frames[0][keep], check_exact=True)


PER_SEED_SUITE = """
description = "each seed its own demonstrations"
seeds = 10
[[settings]]
name = "own"
task = "cartpole"
episodes = 12
demos = "per_seed"
demo_pairs = 300
methods = ["rlbnk_switch", "rlbnk_concat", "bc", "knowledge"]
[smoke]
seeds = 10
episodes = 12
params = { update_timestep = 200 }
"""


@pytest.fixture(scope="module")
def per_seed_plan(tmp_path_factory):
    import textwrap

    folder = tmp_path_factory.mktemp("own")
    (folder / "own.toml").write_text(textwrap.dedent(PER_SEED_SUITE))
    return plan(load_suite("own", folder / "own.toml"), smoke=True)


@pytest.mark.parametrize("method", ["rlbnk_switch", "rlbnk_concat", "bc", "knowledge"])
def test_a_seeds_own_demonstrations_give_the_same_records_in_any_block(per_seed_plan, method, tmp_path, monkeypatch):
    """demos = "per_seed": seed 3 alone, in {0, 1, 2, 3} and in {3, 7, 8, 9}, each seed of the block with
    its own demonstrations and knowledge module (or BC policy): byte-identical records (wall time aside)."""
    from suites.execution.runner import trial_specs
    from suites.store.knowledge import load_knowledge

    monkeypatch.setattr(protocol, "EVAL_EVERY", 5)
    by_seed = {t.seed: t for t in per_seed_plan.trials if t.method.name == method}
    frames, knowledge = [], {}
    for name, seeds in (("alone", [3]), ("low", [0, 1, 2, 3]), ("high", [3, 7, 8, 9])):
        run_dir = tmp_path / name
        spec = trial_specs(per_seed_plan, [[by_seed[s] for s in seeds]], run_dir, run_dir / "cache", False,
                           log=lambda *_: None)[0]
        assert spec["seeds"] == seeds and spec["demos_path"] is None and set(spec["seed_artifacts"]) == set(map(str, seeds))
        if method != "bc":
            for s in seeds:
                knowledge[s] = load_knowledge(results.artifact_path(spec, s, "knowledge"))[0].abstraction.thresholds
        run_trial(spec)
        frames.append(pd.read_parquet(seed_file(run_dir, spec, 3)))
    if method != "bc":  # the seeds' modules really differ, so a mixed-up row would show
        assert len({tuple(t) for t in knowledge.values()}) > 1
    keep = [c for c in results.COLUMNS if c not in results.WALL_TIME_COLUMNS]
    assert len(frames[0]) > 0 and (frames[0]["seed"] == 3).all()
    for other in frames[1:]:
        pd.testing.assert_frame_equal(other[keep], frames[0][keep], check_exact=True)
