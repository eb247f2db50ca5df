"""The greedy-evaluation protocol of learning trials: the checkpoint schedule, the evaluation seeds,
what a checkpoint records, that evaluating leaves training untouched, and how the row kinds split."""

import numpy as np
import pandas as pd
import pytest

from suites.analysis.report import summary_table
from suites.definition import protocol
from suites.definition.registry import load_methods, load_suite, load_tasks
from suites.envs.vector import make_vector_env
from suites.execution import trial
from suites.execution.estimate import cost
from suites.execution.artifacts import DEMO_SEED
from suites.execution.evaluation import greedy_episodes
from suites.execution.plan import plan
from suites.execution.runner import prepare_artifacts
from suites.execution.trial import (CHECKPOINT_SEED_OFFSET, EVAL_SEED_OFFSET, NOISE_SEED_OFFSET, checkpoint_seeds,
                                    learner_records, make_spec, run_trial)
from suites.store import phases
from suites.store import runs
from suites.store.knowledge import load_knowledge

EPISODES = 12


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    the_plan = plan(load_suite("normal"), seeds=1, episodes=EPISODES, smoke=True)
    return run_dir, the_plan, prepare_artifacts(the_plan, run_dir, log=lambda *_: None)


def spec_for(prepared, method, run_dir, seeds=(0,)):
    _, the_plan, artifacts = prepared
    t = next(t for t in the_plan.trials if t.setting.name == "cartpole" and t.method.name == method)
    return make_spec(run_dir, "normal", t.setting, t.method, list(seeds), t.episodes, t.params,
                     *artifacts[("cartpole", method, None)])


def seed_records(run_dir, spec, seed):
    return pd.read_parquet(run_dir / "trials" / f"{spec['members'][str(seed)]}.parquet")


@pytest.fixture()
def every_5(monkeypatch):
    """Checkpoints every 5 episodes, so a 12-episode trial has two mid-training ones (5, 10) and the last."""
    monkeypatch.setattr(protocol, "EVAL_EVERY", 5)


def test_checkpoints_fall_every_eval_every_episodes_and_after_the_last():
    assert protocol.EVAL_EVERY == 50 and protocol.EVAL_EPISODES == 10
    assert protocol.checkpoints(120) == [50, 100, 120]
    assert protocol.checkpoints(100) == [50, 100]
    assert protocol.checkpoints(50) == [50]
    assert protocol.checkpoints(12) == [12]


def test_checkpoint_seeds_are_disjoint_from_every_other_seed():
    trial_seeds = range(100)
    rollouts = 500  # the paper's noise rollouts; each row of a noise evaluation may take a seed of its own
    others = set(trial_seeds) | {DEMO_SEED} | {EVAL_SEED_OFFSET + s for s in trial_seeds}
    others |= {NOISE_SEED_OFFSET + 100 * s + j + row for s in trial_seeds for j in range(5) for row in range(rollouts)}
    ours = [checkpoint_seeds(s) for s in trial_seeds]
    assert all(len(seeds) == protocol.EVAL_EPISODES for seeds in ours)
    flat = [x for seeds in ours for x in seeds]
    assert len(set(flat)) == len(flat)  # no two episodes, of one seed or of two, share a seed
    assert not set(flat) & others
    assert min(flat) == CHECKPOINT_SEED_OFFSET


def test_a_greedy_episode_of_the_expert_balances_the_whole_episode(cartpole_expert):
    """A deterministic policy whose return is known: the shipped expert holds CartPole for 500 steps
    from every evaluation start; a sparse-reward wrapper changes only what the agent would see."""
    expert, _ = cartpole_expert
    task = load_tasks()["cartpole"]

    def decide(obs):
        return np.array([expert(o) for o in obs]), np.zeros(len(obs), dtype=bool)

    dense = greedy_episodes(decide, make_vector_env(task, protocol.EVAL_EPISODES), checkpoint_seeds(0))
    assert (dense["true_return"] == 500).all() and (dense["length"] == 500).all()
    assert (dense["agent_return"] == 500).all() and (dense["knowledge_share"] == 0).all()
    sparse = greedy_episodes(decide, make_vector_env(task, protocol.EVAL_EPISODES, sparse_T=30), checkpoint_seeds(0))
    assert (sparse["true_return"] == 500).all()
    assert (sparse["agent_return"] == 30 * (500 // 30)).all()  # the last partial window is dropped


def test_the_knowledge_share_counts_the_steps_the_guide_decided():
    task = load_tasks()["cartpole"]

    def decide(obs):  # the "guide" acts on every other step of an episode of a fixed length
        decide.t += 1
        return np.ones(len(obs), dtype=np.int64), np.full(len(obs), decide.t % 2 == 0)

    decide.t = 0
    result = greedy_episodes(decide, make_vector_env(task, 3), [5, 6, 7])
    expected = (result["length"] // 2) / result["length"]
    np.testing.assert_allclose(result["knowledge_share"], expected)
    assert (result["knowledge_share"] > 0).all()


@pytest.mark.parametrize("method", ["rlbnk_switch", "dqfd"])
def test_each_seed_is_evaluated_at_every_checkpoint(prepared, method, tmp_path, every_5, monkeypatch):
    used = []

    def spy(decide, venv, seeds):
        used.append(list(seeds))
        return greedy_episodes(decide, venv, seeds)

    monkeypatch.setattr(trial, "greedy_episodes", spy)
    spec = spec_for(prepared, method, tmp_path, seeds=(0, 1))
    run_trial(spec)
    for seed in (0, 1):
        records = seed_records(tmp_path, spec, seed)
        train = phases.training_rows(records, "cartpole")
        checkpoints = phases.checkpoint_rows(records, "cartpole")
        assert len(train) == EPISODES and phases.fixed_policy_rows(records, "cartpole").empty
        assert checkpoints.groupby("after_episode").size().to_dict() == {5: 10, 10: 10, 12: 10}
        for after, rows in checkpoints.groupby("after_episode"):
            assert rows["episode"].tolist() == list(range(1, protocol.EVAL_EPISODES + 1))
            # what the training had done when it was evaluated
            assert (rows["env_steps"] == train.loc[train["episode"] == after, "env_steps"].item()).all()
            assert rows.index.min() == train.index[train["episode"] == after].item() + 1  # right after it
        assert checkpoints["knowledge_share"].between(0, 1).all()
        if method == "rlbnk_switch":
            assert checkpoints["knowledge_share"].max() > 0
        else:
            assert (checkpoints["knowledge_share"] == 0).all()
    # every checkpoint of a seed replays the same starts (common random numbers); the seeds of a block
    # reach their checkpoints in any order
    assert sorted(used) == [checkpoint_seeds(0)] * 3 + [checkpoint_seeds(1)] * 3


@pytest.mark.parametrize("method,episodes", [("rlbnk_switch", 30), ("rlbnk_concat", 30), ("dqfd", EPISODES)])
def test_evaluating_leaves_the_training_records_unchanged(prepared, method, episodes, tmp_path, every_5):
    """The learner's own records without any evaluation, then a trial that evaluates every 5 episodes:
    the same training rows, byte for byte (wall time aside). The budgets are long enough that each
    seed's random stream is drawn again after its first checkpoint (PPO draws 1024 at a time)."""
    spec = spec_for(prepared, method, tmp_path, seeds=(0, 1))
    spec["episodes"] = episodes
    knowledge = load_knowledge(spec["knowledge_path"])[0] if spec["knowledge_path"] else None
    task = load_tasks()["cartpole"]
    _, _, records, policy_of = learner_records(spec, task, knowledge)
    alone = pd.DataFrame([{"seed": spec["seeds"][i], **rec.as_dict()} for i, rec in records])
    run_trial(spec)
    keep = ["seed", "episode", "env_steps", "length", "true_return", "agent_return", "knowledge_share"]
    for i, seed in enumerate(spec["seeds"]):
        records = seed_records(tmp_path, spec, seed)
        checkpoints = phases.checkpoint_rows(records, "cartpole")
        assert checkpoints["after_episode"].unique().tolist() == protocol.checkpoints(episodes)
        trained = phases.training_rows(records, "cartpole")[keep].reset_index(drop=True)
        pd.testing.assert_frame_equal(trained, alone[alone["seed"] == seed][keep].reset_index(drop=True),
                                      check_exact=True)
        # the last checkpoint is the trained policy: evaluated again here, it gives the same episodes
        final = greedy_episodes(policy_of(i).decide_batch, trial.training_env(spec, task, protocol.EVAL_EPISODES),
                                checkpoint_seeds(seed))
        last = checkpoints[checkpoints["after_episode"] == episodes]
        assert last["true_return"].tolist() == final["true_return"].tolist()
        assert last["knowledge_share"].tolist() == final["knowledge_share"].tolist()


def _records(rows):
    base = {"suite": "s", "seed": 0, "env_steps": 0, "length": 1, "agent_return": 0.0, "knowledge_share": 0.0,
            "wall_time": 0.0}
    return pd.DataFrame([{**base, **row} for row in rows], columns=runs.COLUMNS)


def _mixed_records():
    """PPO's training and checkpoints, the expert's evaluations and PPO's noise rollouts of one setting."""
    rows = [{"setting": "s", "method": "ppo", "phase": "train", "after_episode": 0, "episode": e,
             "true_return": float(e)} for e in range(1, 121)]
    rows += [{"setting": "s", "method": "ppo", "phase": "eval", "after_episode": after, "episode": k,
              "true_return": float(after + k)} for after in (50, 100, 120) for k in range(1, 11)]
    rows += [{"setting": "s", "method": "expert", "phase": "eval", "after_episode": 0, "episode": k,
              "true_return": 500.0} for k in range(1, 6)]
    rows += [{"setting": "s_phi0.10", "method": "ppo", "phase": "eval", "after_episode": 120, "episode": k,
              "true_return": 50.0} for k in range(1, 4)]
    return _records(rows)


def test_the_row_kinds_split_without_overlap():
    records = _mixed_records()
    setting = {"name": "s", "noise": [0.1]}
    train = phases.training_rows(records, "s")
    checkpoints = phases.checkpoint_rows(records, "s")
    fixed = phases.fixed_policy_rows(records, "s")
    noise = phases.noise_rows(records, setting)
    assert len(train) == 120 and (train["phase"] == "train").all()
    assert len(checkpoints) == 30 and set(checkpoints["after_episode"]) == {50, 100, 120}
    assert fixed["method"].unique().tolist() == ["expert"] and len(fixed) == 5  # no learner's checkpoint
    assert len(noise) == 3 and (noise["setting"] == "s_phi0.10").all()
    parts = [train.index, checkpoints.index, fixed.index, noise.index]
    assert sum(map(len, parts)) == len(records) and len(set().union(*parts)) == len(records)
    assert phases.noise_rows(records, {"name": "s"}).empty  # a setting without noise has none


def test_the_fixed_policy_summary_row_leaves_out_the_learners_checkpoints():
    from suites.analysis.metrics import per_seed_metrics

    records = _mixed_records()
    per_seed = per_seed_metrics(phases.training_rows(records, "s"), 475, phases.checkpoint_rows(records, "s"))
    table = summary_table(per_seed, phases.fixed_policy_rows(records, "s"), load_methods(), 475)
    lines = table.splitlines()
    assert not any("PPO (fixed policy)" in line for line in lines)
    expert = next(line for line in lines if "Expert (fixed policy)" in line)
    assert "5 evaluated" in expert and "500.0 ± 0.0" in expert
    ppo = next(line for line in lines if line.startswith("| PPO |"))
    assert "125.5 ± 0.0" in ppo  # final greedy: the checkpoint after episode 120, returns 121..130


def test_run_folders_from_before_the_checkpoints_read_as_after_episode_0(tmp_path):
    old = _mixed_records().drop(columns="after_episode")
    old = old[old["phase"] == "train"]
    (tmp_path / "trials").mkdir()
    old.to_parquet(tmp_path / "records.parquet", index=False)
    read = runs.read_records(tmp_path)
    assert (read["after_episode"] == 0).all() and read["after_episode"].dtype == "int64"
    old.to_parquet(tmp_path / "trials" / "s__ppo__seed0.parquet", index=False)  # an old trial file, resumed
    new = _mixed_records()
    new = new[new["method"] == "expert"].assign(seed=1)
    runs.write_trial(tmp_path, "s__expert__seed1", new)
    combined = runs.combine(tmp_path)
    assert list(combined.columns) == runs.COLUMNS and len(combined) == len(old) + len(new)
    assert (combined["after_episode"] == 0).all()


def test_the_estimate_counts_a_learners_checkpoints_and_no_fixed_policys(monkeypatch):
    the_plan = plan(load_suite("normal"), seeds=2)
    blocks = {m: [t for t in the_plan.trials if t.setting.name == "cartpole" and t.method.name == m]
              for m in ("ppo", "expert")}
    episodes = blocks["ppo"][0].episodes
    before = {m: cost.estimate_seconds(group) for m, group in blocks.items()}
    n_before = len(protocol.checkpoints(episodes))
    monkeypatch.setattr(protocol, "EVAL_EVERY", 5)  # ten times the checkpoints
    after = {m: cost.estimate_seconds(group) for m, group in blocks.items()}
    n_after = len(protocol.checkpoints(episodes))
    assert after["ppo"] > before["ppo"] and after["expert"] == before["expert"]
    # two seeds, EVAL_EPISODES greedy episodes of the method's measured length per extra checkpoint
    length = cost.episode_length("cartpole", "ppo", episodes=episodes)  # at the plan's budget
    extra = (2 * (n_after - n_before) * protocol.EVAL_EPISODES * length
             / cost.rate("checkpoint", protocol.EVAL_EPISODES, "cartpole"))
    assert after["ppo"] - before["ppo"] == pytest.approx(extra)
