"""Suite files by path (``run PATH``, ``list PATH``): the tasks and methods of their folder, their
errors, and a run from a folder outside the package through the command line, its report and resume."""

import json
import textwrap

import pandas as pd
import pytest
from test_cli import assert_one_line_exit_2, cli

from suites.definition.registry import (DefinitionError, extended, load_methods, load_tasks, read_definitions,
                                        suite_named)
from suites.store.runs import COLUMNS, WALL_TIME_COLUMNS

SUITE = """
description = "held-out dynamics from a folder of my own"
seeds = 1
methods = ["ppo", "ppo_short_updates"]

[[settings]]
name = "short"
task = "cartpole"
episodes = 12

[[settings]]
name = "held_out"
task = "cartpole_heavy"
episodes = 12

[smoke]
seeds = 1
episodes = 12
params = { update_timestep = 100 }
"""

TASKS = """
[cartpole]                 # a built-in task: only this field changes
max_episode_steps = 15

[cartpole_heavy]           # a new task: CartPole's fields (the 15-step limit too), other physics
variant_of = "cartpole"
physics = { gravity = 12.0, pole_mass = 0.3, pole_length = 2.0, cart_mass = 5.0 }
"""

METHODS = """
[ppo]                      # a built-in method: only its label changes
label = "PPO (this folder's)"

[ppo_short_updates]        # a new method
learner = "ppo"
label = "PPO, 100-step updates"
params = { update_timestep = 100 }
"""


def folder(tmp_path, suite=SUITE, tasks=TASKS, methods=METHODS, name="held_out.toml"):
    """A suite file with its own tasks.toml and methods.toml, outside the package."""
    where = tmp_path / "mine"
    where.mkdir(exist_ok=True)
    for file, text in ((name, suite), ("tasks.toml", tasks), ("methods.toml", methods)):
        if text is not None:
            (where / file).write_text(textwrap.dedent(text))
    return where / name


def error_of(fn, *args) -> str:
    with pytest.raises(DefinitionError) as info:
        fn(*args)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_the_folders_tasks_and_methods_are_merged_over_the_built_in_ones(tmp_path):
    suite = suite_named(str(folder(tmp_path)))
    assert suite.name == "held_out" and [s.name for s in suite.settings] == ["short", "held_out"]
    held_out = suite.settings[1]
    assert held_out.physics == {"pole_length": 2.0, "cart_mass": 5.0, "gravity": 12.0, "pole_mass": 0.3}
    with extended(suite.definitions):
        tasks, methods = load_tasks(), load_methods()
    builtin_tasks, builtin_methods = load_tasks(), load_methods()  # outside: the package's alone
    assert tasks["cartpole"].max_episode_steps == 15 and builtin_tasks["cartpole"].max_episode_steps == 500
    assert tasks["cartpole"].features == builtin_tasks["cartpole"].features  # the other fields are the built-in's
    assert tasks["cartpole_heavy"].max_episode_steps == 15 and "cartpole_heavy" not in builtin_tasks
    assert tasks["cartpole_v0"].max_episode_steps == 200  # a built-in variant keeps its own limit
    assert methods["ppo"].label == "PPO (this folder's)" and methods["ppo"].learner == "ppo"
    assert methods["ppo_short_updates"].params == {"update_timestep": 100}
    assert builtin_methods["ppo"].label == "PPO" and "ppo_short_updates" not in builtin_methods
    # plain data: what crosses to the workers and into the manifest
    assert json.loads(json.dumps(suite.to_dict()))["definitions"]["tasks"]["tables"]["cartpole"] == {
        "max_episode_steps": 15}


def test_a_suite_file_alone_needs_no_tasks_or_methods_files(tmp_path):
    path = folder(tmp_path, suite=SUITE.replace('"ppo", "ppo_short_updates"', '"ppo"')
                  .replace("cartpole_heavy", "cartpole"), tasks=None, methods=None)
    suite = suite_named(str(path))
    assert suite.methods == ("ppo",) and suite.definitions["file"] == str(path.resolve())


def test_a_missing_suite_file_names_it_and_the_rule(tmp_path):
    msg = error_of(suite_named, str(tmp_path / "nope.toml"))
    assert f"{tmp_path / 'nope.toml'}: suite file not found" in msg and "built-in suites: all" in msg
    assert "unknown suite 'nope'" in error_of(suite_named, "nope")  # a name stays a name


@pytest.mark.parametrize("kind,old,new,expect", [
    ("tasks", "max_episode_steps = 15", "max_episode_steps = 0", "field 'cartpole.max_episode_steps': must be >= 1"),
    ("tasks", "max_episode_steps = 15", "max_episod_steps = 15", "field 'cartpole.max_episod_steps': unknown field"),
    ("tasks", 'variant_of = "cartpole"\n', "", "field 'cartpole_heavy.env': required field is missing"),
    ("tasks", 'variant_of = "cartpole"', 'variant_of = "cartpole_v0"', "field 'cartpole_heavy.variant_of': "
                                                                       "'cartpole_v0' is not allowed"),
    ("methods", 'learner = "ppo"', 'learner = "ppx"', "field 'ppo_short_updates.learner': 'ppx' is not allowed; "
                                                     "allowed: bc, dqfd, expert, knowledge, ppo, ppo_finetune"),
    ("methods", "params = { update_timestep = 100 }", "params = { update_timestep = -1 }",
     "ppo_short_updates.params"),
    ("methods", 'label = "PPO (this folder\'s)"', 'guide = "swich"', "field 'ppo.guide': 'swich' is not allowed"),
])
def test_a_bad_field_in_the_folders_files_names_that_file(tmp_path, kind, old, new, expect):
    text = {"tasks": TASKS, "methods": METHODS}[kind]
    assert old in text
    path = folder(tmp_path, **{kind: text.replace(old, new)})
    msg = error_of(suite_named, str(path))
    assert msg.startswith(f"{path.parent / (kind + '.toml')}: ") and expect in msg, msg


def test_include_takes_built_in_suites_and_sibling_files(tmp_path):
    path = folder(tmp_path)
    (path.parent / "both.toml").write_text('description = "x"\ninclude = ["held_out.toml", "cartpole_v0"]\n')
    suite = suite_named(str(path.parent / "both.toml"))
    assert [s.name for s in suite.settings][:2] == ["short", "held_out"] and "cartpole_v0" in suite.settings[2].name
    assert {s.suite for s in suite.settings} == {"held_out", "cartpole_v0"}
    (path.parent / "normal.toml").write_text('include = ["normal"]\n')  # the built-in, not itself
    assert [s.name for s in suite_named(str(path.parent / "normal.toml")).settings] == ["cartpole", "catcher",
                                                                                       "flappybird"]
    (path.parent / "loop.toml").write_text('include = ["both.toml"]\n')
    (path.parent / "both.toml").write_text('include = ["loop.toml"]\n')
    assert "includes itself" in error_of(suite_named, str(path.parent / "loop.toml"))
    (path.parent / "gap.toml").write_text('include = ["missing.toml"]\n')
    msg = error_of(suite_named, str(path.parent / "gap.toml"))
    assert "gap.toml: field 'include[0]': no suite file 'missing.toml' next to gap.toml" in msg


def test_the_folders_definitions_are_part_of_what_a_resume_must_match(tmp_path):
    from suites.execution.plan import plan

    path = folder(tmp_path)
    before = plan(suite_named(str(path)), smoke=True).key()
    assert before["suite"] == "held_out" and len(before["definitions"]) == 16
    (path.parent / "methods.toml").write_text(METHODS.replace("update_timestep = 100", "update_timestep = 50"))
    assert plan(suite_named(str(path)), smoke=True).key()["definitions"] != before["definitions"]
    assert "definitions" not in plan(suite_named("normal"), smoke=True).key()  # built-in runs: as before


def test_the_command_line_errors_are_one_line(tmp_path):
    assert_one_line_exit_2(cli("run", str(tmp_path / "none.toml"), "--dry-run", cwd=tmp_path), "suite file not found")
    assert_one_line_exit_2(cli("list", "missing/suite.toml", cwd=tmp_path), "missing/suite.toml: suite file not found")
    path = folder(tmp_path, tasks=TASKS.replace("max_episode_steps = 15", "max_episode_steps = 0"))
    assert_one_line_exit_2(cli("run", str(path), "--smoke", cwd=tmp_path),
                           f"{path.parent / 'tasks.toml'}: field 'cartpole.max_episode_steps': must be >= 1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]  # nothing written


def test_list_and_dry_run_of_a_suite_file(tmp_path):
    path = folder(tmp_path)
    out = cli("list", str(path), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("held_out: held-out dynamics") and "ppo_short_updates" in out.stdout
    assert "normal:" not in out.stdout
    dry = cli("run", str(path), "--dry-run", "--smoke", "--num-cpus", "1", cwd=tmp_path)
    assert dry.returncode == 0, dry.stderr
    assert "suite held_out: 4 trials" in dry.stdout and "held_out__ppo_short_updates__seeds0" in dry.stdout
    assert "12 episodes x  1  <=         180 steps" in dry.stdout  # the folder's 15-step limit
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


@pytest.mark.slow
def test_a_suite_from_a_folder_outside_the_package_runs_reports_and_resumes(tmp_path):
    path = folder(tmp_path)
    run_dir = tmp_path / "run"
    args = ["--num-cpus", "1", "--cache-dir", str(tmp_path / "cache")]
    out = cli("run", str(path), "--smoke", "--out", str(run_dir), *args, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    records = pd.read_parquet(run_dir / "records.parquet")
    assert set(records["method"]) == {"ppo", "ppo_short_updates"} and set(records["suite"]) == {"held_out"}
    assert set(records["setting"]) == {"short", "held_out"}
    # the workers ran the folder's tasks: its 15-step limit, in the built-in task and the new one
    for setting, rows in records.groupby("setting"):
        assert rows["length"].max() == 15, setting
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["suite"]["definitions"]["file"] == str(path.resolve())
    held_out = next(s for s in manifest["suite"]["settings"] if s["name"] == "held_out")
    assert held_out["physics"]["gravity"] == 12.0 and held_out["physics"]["cart_mass"] == 5.0
    assert manifest["trials"]["short__ppo_short_updates__seed0"]["params"]["update_timestep"] == 100
    report = (run_dir / "report" / "report.md").read_text()
    assert "PPO (this folder's)" in report and "PPO, 100-step updates" in report

    # its saved policies, re-evaluated in the folder's own MDPs (the run's definitions, from its manifest)
    noisy = cli("evaluate", str(run_dir), "--noise", "0.3", cwd=tmp_path)
    assert noisy.returncode == 0, noisy.stderr
    assert "| held_out@noise0.30 | ppo_short_updates |" in noisy.stdout

    # resume: a deleted seed runs again, byte for byte the same
    lost = run_dir / "trials" / "held_out__ppo__seed0.parquet"
    before = pd.read_parquet(lost)
    lost.unlink()
    again = cli("run", str(path), "--resume", str(run_dir), "--no-report", *args, cwd=tmp_path)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "resuming: 3 finished trials kept, 1 to run" in again.stdout
    keep = [c for c in COLUMNS if c not in WALL_TIME_COLUMNS]
    pd.testing.assert_frame_equal(pd.read_parquet(lost)[keep], before[keep])
    # ... but not with other definitions, nor as another suite
    (path.parent / "methods.toml").write_text(METHODS.replace("update_timestep = 100", "update_timestep = 50"))
    changed = cli("run", str(path), "--resume", str(run_dir), *args, cwd=tmp_path)
    assert changed.returncode == 2 and "that run was made with {'definitions': " in changed.stderr, changed.stderr
    other = cli("run", "normal", "--resume", str(run_dir), *args, cwd=tmp_path)
    assert_one_line_exit_2(other, f"holds a run of suite 'held_out' (from {path.resolve()}), not 'normal'")
