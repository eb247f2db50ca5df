"""``python -m suites evaluate``: saved policies under new noise or physics, beside the run. Under the
noise setting's own levels it gives the noise trial's rows back; at Phi = 0 it is a greedy rollout;
with the setting's own physics it replays the final checkpoint; the run's records stay as they were."""

import numpy as np
import pandas as pd
import pytest

from policy_runs import run_folder
from suites.cli import main
from suites.definition.registry import load_suite, load_tasks
from suites.execution.evaluation import make_vector_cartpole
from suites.execution.reevaluate import reevaluate
from suites.execution.trial import NOISE_SEED_OFFSET
from suites.store import phases
from suites.store.policies import load_policy, saved_policies
from suites.store.runs import COLUMNS

SAME = ["method", "seed", "after_episode", "episode", "env_steps", "length", "true_return", "agent_return",
        "noise_phi", "pole_length", "gravity"]  # the setting columns say the condition too


def run_files(run_dir):
    """The bytes of every file the run itself wrote (records, trial files)."""
    files = [run_dir / "records.parquet", run_dir / "records.csv", *sorted((run_dir / "trials").iterdir())]
    return {p.name: p.read_bytes() for p in files}


@pytest.fixture(scope="module")
def noise_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("noise")
    specs = run_folder("noise", run_dir, [("noise", "rlbnk_switch"), ("noise", "ppo")], 4, seeds=(0, 1))
    return run_dir, specs[0]["setting"]


@pytest.fixture(scope="module")
def normal_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("normal")
    run_folder("normal", run_dir, [("cartpole", m) for m in ("rlbnk_switch", "dqfd", "ppo")], 4)
    run_folder("normal", run_dir, [("flappybird", "ppo")], 2)
    return run_dir


def test_the_noise_settings_own_levels_give_its_rows_back(noise_run):
    run_dir, setting = noise_run
    before = run_files(run_dir)
    lines = []
    out, frame = reevaluate(run_dir, noise=[0.3, 0.1], log=lines.append)  # not in the setting's order
    assert out == run_dir / "evaluations" / "noise0.30+0.10.parquet" and out.with_suffix(".csv").exists()
    assert list(frame.columns) == COLUMNS and (frame["phase"] == "eval").all() and (frame["suite"] == "noise").all()
    records = pd.read_parquet(run_dir / "records.parquet")
    for phi in (0.1, 0.3):
        ours = frame[frame["setting"] == f"noise@noise{phi:.2f}"]
        theirs = records[records["setting"] == f"noise_phi{phi:.2f}"]
        assert len(ours) == 2 * 2 * setting["noise_rollouts"]  # two methods, two seeds
        key = ["method", "seed", "episode"]
        pd.testing.assert_frame_equal(ours.sort_values(key)[SAME].reset_index(drop=True),
                                      theirs.sort_values(key)[SAME].reset_index(drop=True), check_exact=True)
    assert run_files(run_dir) == before  # the run's own records are untouched
    assert any("noise@noise0.30" in line and "rlbnk_switch" in line for line in lines)  # the summary table


def test_phi_0_is_a_greedy_rollout_with_the_noise_suites_rollouts(normal_run):
    _, frame = reevaluate(normal_run, noise=[0.0], log=lambda *_: None)
    suite = load_suite("noise")
    rollouts = suite.settings[0].noise_rollouts  # a normal run (not a smoke run): the noise suite's 500
    j = len(suite.settings[0].noise)  # Phi = 0 is none of its levels
    task = load_tasks()["cartpole"]
    assert set(frame["setting"]) == {"cartpole@noise0.00"}  # FlappyBird's policy is skipped
    for path in saved_policies(normal_run):
        saved = load_policy(path)
        if saved.meta["task"] != "cartpole":
            continue
        envs = make_vector_cartpole(rollouts, saved.meta["setting"]["physics"], task.max_episode_steps)
        obs, _ = envs.reset(seed=NOISE_SEED_OFFSET + 100 * saved.seed + j)
        returns, alive = np.zeros(rollouts), np.ones(rollouts, dtype=bool)
        while alive.any():  # greedy, no noise at all
            obs, reward, terminated, truncated, _ = envs.step(saved.act_batch(obs))
            returns += np.where(alive, reward, 0.0)
            alive &= ~(terminated | truncated)
        ours = frame[(frame["method"] == saved.method) & (frame["seed"] == saved.seed)]
        assert ours["true_return"].tolist() == returns.tolist() and ours["episode"].tolist() == list(
            range(1, rollouts + 1))


def test_the_settings_own_physics_replay_the_final_checkpoint(normal_run):
    before = run_files(normal_run)
    out, frame = reevaluate(normal_run, physics={"pole_length": 1.0}, log=lambda *_: None)
    assert out.name == "pole_length1.parquet" and set(frame["setting"]) == {"cartpole@pole_length1"}
    records = pd.read_parquet(normal_run / "records.parquet")
    final = phases.checkpoint_rows(records, "cartpole")
    final = final[final["after_episode"] == 4]
    key = ["method", "seed", "episode"]
    keep = SAME + ["knowledge_share"]
    pd.testing.assert_frame_equal(frame.sort_values(key)[keep].reset_index(drop=True),
                                  final.sort_values(key)[keep].reset_index(drop=True), check_exact=True)
    held_out = reevaluate(normal_run, physics={"gravity": 12.0, "pole_mass": 0.3}, log=lambda *_: None)[1]
    assert set(held_out["setting"]) == {"cartpole@gravity12+pole_mass0.3"} and len(held_out) == len(frame)
    assert (held_out["gravity"] == 12.0).all() and (held_out["pole_mass"] == 0.3).all()
    assert (held_out["cart_mass"] == 1.0).all() and (held_out["noise_phi"] == 0.0).all()
    assert run_files(normal_run) == before


def run_cli(*args):
    try:
        return main(list(args))
    except SystemExit as exc:
        return exc.code


def test_the_command_prints_the_summary(normal_run, capsys):
    assert run_cli("evaluate", str(normal_run), "--physics", "gravity=12") == 0
    out = capsys.readouterr().out
    assert "| setting | method | return (mean ± std over seeds) | seeds |" in out
    assert "| cartpole@gravity12 | rlbnk_switch |" in out and "skipped (not CartPole): flappybird" in out


@pytest.mark.parametrize("args,needle", [
    (["--physics", "mass=2"], "CartPole physics 'mass' is unknown; allowed: pole_length, cart_mass"),
    (["--physics", "tau=0"], "CartPole physics 'tau' must be a positive finite number"),
    (["--noise", "-0.1"], "--noise: must be a finite number >= 0"),
    (["--noise", "0.1", "--physics", "tau=0.01"], "not allowed with argument"),
    ([], "one of the arguments --physics --noise is required"),
])
def test_bad_arguments_are_one_line_and_exit_2(normal_run, args, needle, capsys):
    assert run_cli("evaluate", str(normal_run), *args) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and needle in lines[0]


def test_a_run_without_cartpole_policies_is_one_line(normal_run, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert run_cli("evaluate", str(tmp_path / "empty"), "--noise", "0.3") == 2
    assert "no saved policies" in capsys.readouterr().err
    ple = tmp_path / "ple"
    (ple / "policies").mkdir(parents=True)
    (ple / "artifacts").mkdir()
    path = next(p for p in saved_policies(normal_run) if p.name.startswith("flappybird"))
    (ple / "policies" / path.name).write_bytes(path.read_bytes())
    assert run_cli("evaluate", str(ple), "--noise", "0.3") == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and "no saved CartPole policy" in lines[0] and "saved: flappybird" in lines[0]
    assert not (ple / "evaluations").exists()
