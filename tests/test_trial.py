"""A trial run directly (no Ray): records, determinism, failure files."""

import numpy as np
import pandas as pd
import pytest

from suites import results
from suites.registry import load_suite
from suites.runner import plan, prepare_artifacts
from suites.trial import make_spec, run_trial


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    the_plan = plan(load_suite("normal"), seeds=1, episodes=15, smoke=True)
    artifacts = prepare_artifacts(the_plan, run_dir, log=lambda *_: None)
    return run_dir, the_plan, artifacts


def spec_for(prepared, method, run_dir=None):
    base_dir, the_plan, artifacts = prepared
    t = next(t for t in the_plan.trials if t.method.name == method)
    return make_spec(run_dir or base_dir, "normal", t.setting, t.method, t.seed, t.episodes, t.ppo_params,
                     artifacts[(t.setting.name, t.method.name)])


@pytest.mark.parametrize("method", ["ppo", "rlbnk_switch", "rlbnk_concat", "expert", "knowledge"])
def test_trial_writes_tidy_records(prepared, method):
    spec = spec_for(prepared, method)
    summary = run_trial(spec)
    frame = pd.read_parquet(prepared[0] / "trials" / f"{spec['trial_id']}.parquet")
    assert list(frame.columns) == results.COLUMNS
    assert (frame["method"] == method).all() and (frame["setting"] == "cartpole").all()
    assert frame["episode"].tolist() == list(range(1, len(frame) + 1))
    assert np.all(np.diff(frame["env_steps"]) == frame["length"].iloc[1:].to_numpy())
    assert summary["episodes"] == len(frame)
    if method == "rlbnk_switch":
        assert frame["knowledge_share"].between(0, 1).all() and frame["knowledge_share"].max() > 0
    if method == "knowledge":
        assert (frame["knowledge_share"] == 1.0).all() and (frame["phase"] == "eval").all()
    if method in ("ppo", "rlbnk_concat"):
        assert (frame["knowledge_share"] == 0.0).all() and (frame["phase"] == "train").all()
    # normal reward: what the agent saw is the task's reward
    assert (frame["true_return"] == frame["agent_return"]).all()


def test_same_seed_gives_identical_records(prepared, tmp_path):
    frames = []
    for name in ("a", "b"):
        spec = spec_for(prepared, "rlbnk_switch", run_dir=tmp_path / name)
        run_trial(spec)
        frames.append(pd.read_parquet(tmp_path / name / "trials" / f"{spec['trial_id']}.parquet"))
    keep = [c for c in results.COLUMNS if c not in results.WALL_TIME_COLUMNS]
    pd.testing.assert_frame_equal(frames[0][keep], frames[1][keep])


def test_failing_trial_writes_its_error_and_raises(prepared, tmp_path):
    spec = spec_for(prepared, "rlbnk_switch", run_dir=tmp_path)
    spec["knowledge_path"] = str(tmp_path / "missing.json")
    with pytest.raises(FileNotFoundError):
        run_trial(spec)
    error = (tmp_path / "trials" / f"{spec['trial_id']}.error").read_text()
    assert "FileNotFoundError" in error
    assert not (tmp_path / "trials" / f"{spec['trial_id']}.parquet").exists()
