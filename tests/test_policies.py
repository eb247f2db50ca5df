"""Saved policies: every learning trial writes one file per seed, before that seed's records; the file
alone (with the run's knowledge module) rebuilds a policy that acts as the trained one did; saving
changes no record."""

import numpy as np
import pandas as pd
import pytest

from policy_runs import trial_specs
from suites.learners import ppo as ppo_learner
from suites.definition import protocol
from suites.definition.registry import load_tasks
from suites.execution.evaluation import greedy_episodes
from suites.execution.trial import checkpoint_seeds, run_trial, training_env
from suites.store import phases, policies
from suites.store import runs as results
from suites.store.policies import PolicyFileError, load_policy, policy_path, saved_policies

EPISODES = 4
BC_SHORT = {"bc": {"max_epochs": 25}}  # a short fit: what is saved is the fit, whatever its length

CASES = [("normal", "cartpole", "ppo"), ("normal", "cartpole", "rlbnk_switch"), ("normal", "cartpole", "rlbnk_concat"),
         ("normal", "cartpole", "dqfd"), ("normal", "cartpole", "bc"),
         ("generalization", "pole_length", "ppo_finetune"),
         ("obs_norm", "flappybird_obsnorm", "rlbnk_switch")]  # obs_norm: the saved input scaling


def observations(task, spec, n=300):
    """Observations to act on: uniform over a box 1.5x the task's ranges, and demonstration states
    (where the knowledge module is confident)."""
    rng = np.random.default_rng(0)
    low, high = np.array(task.obs_low), np.array(task.obs_high)
    mid, half = (low + high) / 2, 0.75 * (high - low)
    batch = [rng.uniform(mid - half, mid + half, size=(n, task.obs_dim))]
    if spec["demos_path"]:
        from suites.store.demos import load

        batch.append(load(spec["demos_path"]).obs[:n])
    return np.concatenate(batch).astype(np.float32)


def spy_on_saving(monkeypatch, batch):
    """What each trained policy decides on ``batch`` at the moment it is saved, by trial id; checks
    that the policy comes before the seed's records."""
    live, original = {}, policies.save_policy

    def spy(run_dir, trial_id, spec, seed, policy, *args):
        assert not (run_dir / "trials" / f"{trial_id}.parquet").exists()  # a seed with records has its policy
        if hasattr(policy, "decide_batch"):
            live[trial_id] = policy.decide_batch(batch)
        else:
            live[trial_id] = (policy.act_batch(batch), np.zeros(len(batch), dtype=bool))
        return original(run_dir, trial_id, spec, seed, policy, *args)

    monkeypatch.setattr(policies, "save_policy", spy)
    return live


@pytest.mark.parametrize("suite,setting,method", CASES)
def test_a_saved_policy_acts_as_the_trained_one(suite, setting, method, tmp_path, monkeypatch):
    spec = trial_specs(suite, tmp_path, [(setting, method)], EPISODES, seeds=(0, 1), params=BC_SHORT)[0]
    task = load_tasks()[spec["setting"]["task"]]
    batch = observations(task, spec)
    live = spy_on_saving(monkeypatch, batch)
    run_trial(spec)
    assert sorted(p.stem for p in saved_policies(tmp_path)) == sorted(spec["members"].values())
    for seed in spec["seeds"]:  # seed 1 is the second row of the block's stacked networks
        tid = spec["members"][str(seed)]
        saved = load_policy(policy_path(tmp_path, tid))
        assert (saved.setting, saved.method, saved.seed, saved.meta["task"]) == (setting, method, seed, task.name)
        assert saved.meta["eval_seeds"] == checkpoint_seeds(seed)
        knowledge = saved.meta["knowledge"]
        assert (knowledge is None) == (spec["knowledge_path"] is None)  # referenced, not copied
        if knowledge:
            assert knowledge["file"].startswith("knowledge-") and len(knowledge["sha256"]) == 64
        assert (saved.meta["obs_scale"] is not None) == (spec["setting"]["obs_norm"] != "none")
        actions, by_knowledge = saved.decide_batch(batch)
        np.testing.assert_array_equal(actions, live[tid][0])
        np.testing.assert_array_equal(by_knowledge, live[tid][1])
        np.testing.assert_array_equal(saved.act_batch(batch), actions)
        if spec["method"]["guide"] == "switch":
            assert by_knowledge.any() and not by_knowledge.all()
        if method == "bc":
            continue  # a fixed policy: no checkpoint to replay
        # the saved policy replays its final checkpoint: the same episodes as the records
        records = pd.read_parquet(tmp_path / "trials" / f"{tid}.parquet")
        last = phases.checkpoint_rows(records, setting)
        last = last[last["after_episode"] == EPISODES]
        again = greedy_episodes(saved.decide_batch, training_env(spec, task, protocol.EVAL_EPISODES),
                                saved.meta["eval_seeds"])
        assert last["true_return"].tolist() == again["true_return"].tolist()
        assert last["knowledge_share"].tolist() == again["knowledge_share"].tolist()
        assert saved.meta["after_episode"] == EPISODES
        assert saved.meta["env_steps"] == phases.training_rows(records, setting)["env_steps"].max()


@pytest.mark.parametrize("method", ["rlbnk_switch", "dqfd", "bc"])
def test_saving_changes_no_record(method, tmp_path, monkeypatch):
    """A block that saves its policies and the same block with saving switched off: the same records,
    bit for bit (wall time aside), for both seeds (seed 0's file is written while seed 1 still runs)."""
    spec = trial_specs("normal", tmp_path / "saved", [("cartpole", method)], EPISODES, seeds=(0, 1),
                       params=BC_SHORT)[0]
    run_trial(spec)
    monkeypatch.setattr(policies, "save_policy", lambda *args, **kwargs: None)
    unsaved = dict(spec, run_dir=str(tmp_path / "unsaved"))
    run_trial(unsaved)
    assert len(saved_policies(tmp_path / "saved")) == 2 and not saved_policies(tmp_path / "unsaved")
    keep = [c for c in results.COLUMNS if c not in results.WALL_TIME_COLUMNS]
    for tid in spec["members"].values():
        a = pd.read_parquet(tmp_path / "saved" / "trials" / f"{tid}.parquet")
        b = pd.read_parquet(tmp_path / "unsaved" / "trials" / f"{tid}.parquet")
        pd.testing.assert_frame_equal(a[keep], b[keep], check_exact=True)


def test_a_rerun_block_saves_the_same_policy(tmp_path):
    """A retried or resumed seed trains again: its new file holds the same weights."""
    arrays = []
    for name in ("first", "again"):
        spec = trial_specs("normal", tmp_path / name, [("cartpole", "rlbnk_concat")], EPISODES)[0]
        run_trial(spec)
        with np.load(policy_path(tmp_path / name, spec["members"]["0"])) as data:
            arrays.append({k: data[k] for k in data.files if k != "meta"})
    assert arrays[0].keys() == arrays[1].keys() and set(ppo_learner.STATE) <= arrays[0].keys()
    for key in arrays[0]:
        np.testing.assert_array_equal(arrays[0][key], arrays[1][key])


def test_fixed_policies_save_nothing(tmp_path):
    for spec in trial_specs("normal", tmp_path, [("cartpole", "expert"), ("cartpole", "knowledge")], EPISODES):
        run_trial(spec)
    assert len(list((tmp_path / "trials").glob("*.parquet"))) == 2 and not saved_policies(tmp_path)


def test_a_changed_or_missing_knowledge_module_is_one_line(tmp_path):
    spec = trial_specs("normal", tmp_path, [("cartpole", "rlbnk_switch")], 2)[0]
    run_trial(spec)
    path = policy_path(tmp_path, spec["members"]["0"])
    knowledge = tmp_path / "artifacts" / load_policy(path).meta["knowledge"]["file"]
    knowledge.write_text(knowledge.read_text().replace("\n", "\n "))  # the same module, other bytes
    with pytest.raises(PolicyFileError, match="has changed since training"):
        load_policy(path)
    knowledge.unlink()
    with pytest.raises(PolicyFileError, match="knowledge module .* is missing"):
        load_policy(path)
    path.write_bytes(b"not a zip")
    with pytest.raises(PolicyFileError, match="not a readable policy file") as err:
        load_policy(path)
    assert "\n" not in str(err.value)



def test_a_policy_without_a_file_format_is_not_saved(tmp_path):
    """A learner this format does not know (a plug-in's own policy) leaves no file, and no failure."""
    spec = {"suite": "normal", "setting": {"task": "cartpole"}, "method": {}, "params": {}, "knowledge_path": None}
    assert policies.save_policy(tmp_path, "cartpole__mine__seed0", spec, 0, object(), [1], 1, 1) is None
    assert not saved_policies(tmp_path)
