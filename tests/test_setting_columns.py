"""Tidy setting columns: every row says, as numbers, the reward period T, the noise level Phi and
the physics of the MDP it ran in, so analyses group by them without parsing setting names."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from suites.analysis.leaderboard import collect, leaderboard, to_markdown
from suites.definition.registry import load_suite
from suites.envs.cartpole import PHYSICS
from suites.execution.plan import artifact_key, plan
from suites.execution.runner import prepare_artifacts
from suites.execution.trial import make_spec, run_trial
from suites.store import runs

DEFAULTS = {name: default for name, (default, _) in PHYSICS.items()}


def run_one(suite_name, run_dir, setting, method, episodes=4):
    """One seed of one (setting, method) of a suite at smoke budget, run directly (no Ray)."""
    suite = load_suite(suite_name)
    the_plan = plan(suite, seeds=1, episodes=episodes, smoke=True)
    t = next(t for t in the_plan.trials if t.setting.name == setting and t.method.name == method)
    artifacts = prepare_artifacts(the_plan, run_dir, log=lambda *_: None, trials=[t])
    spec = make_spec(run_dir, suite_name, t.setting, t.method, [0], t.episodes, t.params, *artifacts[artifact_key(t)])
    run_trial(spec)
    return pd.read_parquet(run_dir / "trials" / f"{spec['members']['0']}.parquet")


def test_the_columns_are_in_every_trial_file_and_numeric(tmp_path):
    frame = run_one("sparse_reward", tmp_path, "sparse_T50", "ppo")
    assert list(frame.columns) == runs.COLUMNS
    for column in runs.SETTING_COLUMNS:
        assert frame[column].dtype == np.float64, column
    assert (frame["reward_T"] == 50.0).all()
    assert (frame["noise_phi"] == 0.0).all()
    for name, default in DEFAULTS.items():  # CartPole-v1's physics, none of it set by the setting
        assert (frame[name] == default).all(), name


def test_noise_rows_carry_their_phi_and_groupby_needs_no_names(tmp_path):
    frame = run_one("noise", tmp_path, "noise", "ppo", episodes=3)
    noisy = frame[frame["setting"] != "noise"]
    own = frame[frame["setting"] == "noise"]
    assert (own["noise_phi"] == 0.0).all()  # training and checkpoint episodes saw no noise
    assert own["reward_T"].isna().all()  # dense reward
    # the Phi column and the Phi in the setting's name agree row by row
    named = noisy["setting"].str.rsplit("_phi", n=1).str[1].astype(float)
    assert np.allclose(noisy["noise_phi"], named)
    sizes = noisy.groupby("noise_phi").size()
    assert sizes.index.tolist() == [0.1, 0.2, 0.3, 0.4, 0.5]
    assert sizes.nunique() == 1


def test_changed_dynamics_are_in_the_rows_and_the_ple_games_have_none(tmp_path):
    frame = run_one("generalization", tmp_path / "g", "pole_length", "ppo")
    assert (frame["pole_length"] == 3.0).all()  # the target MDP the agent learnt in, not the source
    others = [n for n in DEFAULTS if n != "pole_length"]
    assert all((frame[n] == DEFAULTS[n]).all() for n in others)
    catcher = run_one("normal", tmp_path / "c", "catcher", "ppo", episodes=2)
    assert catcher[runs.PHYSICS_COLUMNS].isna().all().all()
    assert catcher["reward_T"].isna().all() and (catcher["noise_phi"] == 0.0).all()


def test_records_from_before_the_columns_get_them_from_the_manifest(tmp_path):
    suite = load_suite("noise")
    setting = suite.settings[0]
    old = pd.DataFrame({"suite": "noise", "setting": ["noise", f"noise_phi{setting.noise[2]:.2f}", "elsewhere"],
                        "method": "ppo", "seed": 0, "phase": ["train", "eval", "eval"], "after_episode": [0, 3, 3],
                        "episode": 1, "env_steps": 10, "length": 10, "true_return": 10.0, "agent_return": 10.0,
                        "knowledge_share": 0.0, "wall_time": 0.1})
    (tmp_path / "trials").mkdir()
    old.to_parquet(tmp_path / "trials" / "x.parquet")
    manifest = {"suite": {"settings": [{"name": "noise", "task": "cartpole", "physics": {"pole_length": 2.0},
                                        "sparse_T": None, "noise": list(setting.noise)}]}}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    frame = runs.combine(tmp_path).set_index("setting")
    assert frame.loc["noise", "noise_phi"] == 0.0
    assert frame.loc[f"noise_phi{setting.noise[2]:.2f}", "noise_phi"] == pytest.approx(setting.noise[2])
    assert frame.loc["noise", "pole_length"] == 2.0 and frame.loc["noise", "gravity"] == DEFAULTS["gravity"]
    assert math.isnan(frame.loc["noise", "reward_T"])
    assert frame.loc["elsewhere", runs.SETTING_COLUMNS].isna().all()  # not in the manifest: unknown, not guessed


def test_the_leaderboard_states_each_settings_conditions(tmp_path):
    run_dir = tmp_path / "run"
    frames = [run_one("sparse_reward", run_dir, "sparse_T25", m) for m in ("ppo", "rlbnk_switch")]
    runs.write_manifest(run_dir, {"run_format": runs.RUN_FORMAT,
                                  "suite": {"settings": [{"name": "sparse_T25", "task": "cartpole", "sparse_T": 25}]}})
    runs.combine(run_dir)
    table = leaderboard(*collect([run_dir]))
    assert (table["reward_T"] == 25.0).all() and (table["noise_phi"] == 0.0).all()
    assert "Conditions: sparse reward T = 25." in to_markdown(table)
    assert len(frames) == 2
