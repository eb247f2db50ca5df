"""Limits stated, not hung on: a plan above a bound fails in one line before it is built, and physics
on a task that has none says so."""

import textwrap

import pytest
from test_cli import assert_one_line_exit_2, cli

from suites.definition.registry import MAX_EPISODES, MAX_SEEDS, MAX_TRIALS, DefinitionError, suite_named
from suites.execution import plan as planning
from suites.execution.adaptive import check_options
from suites.execution.plan import RunError, plan

SUITE = """
seeds = {seeds}
methods = ["ppo"]

[[settings]]
name = "{task}"
task = "{task}"
episodes = 10
{extra}
"""


def suite_file(tmp_path, seeds=1, task="cartpole", extra=""):
    path = tmp_path / "mine.toml"
    path.write_text(textwrap.dedent(SUITE.format(seeds=seeds, task=task, extra=extra)))
    return path


@pytest.fixture
def nothing_built(monkeypatch):
    """A plan above a bound must fail before a single trial is made (building is linear in them)."""
    def refuse(*args, **kwargs):
        raise AssertionError("a trial was built before the bound was checked")

    monkeypatch.setattr(planning, "PlannedTrial", refuse)


def test_too_many_seeds_on_the_command_line_fail_before_the_plan_is_built(nothing_built):
    with pytest.raises(RunError, match=f"--seeds 100000000: at most {MAX_SEEDS:,} "):
        plan(suite_named("normal"), seeds=100_000_000)
    with pytest.raises(RunError, match=f"--episodes {MAX_EPISODES + 1}: at most {MAX_EPISODES:,} "):
        plan(suite_named("normal"), episodes=MAX_EPISODES + 1)


def test_too_many_trials_fail_before_the_plan_is_built(nothing_built):
    suite = suite_named("all")
    pairs = sum(len(s.methods) for s in suite.settings)
    seeds = MAX_TRIALS // pairs + 1
    assert seeds <= MAX_SEEDS  # so it is the trials' bound that refuses it
    with pytest.raises(RunError, match=f"{pairs * seeds:,} trials .* at most {MAX_TRIALS:,}"):
        plan(suite, seeds=seeds)


def test_the_bounds_themselves_are_allowed():
    assert len(plan(suite_named("normal"), seeds=1, episodes=MAX_EPISODES).trials) == 24  # 3 settings x 8 methods
    assert check_options(5, MAX_SEEDS, "pocock")[-1] == MAX_SEEDS
    with pytest.raises(RunError, match=f"--max-seeds {MAX_SEEDS + 1}: at most"):
        check_options(5, MAX_SEEDS + 1, "pocock")


def test_a_suite_file_with_too_many_seeds_fails_on_loading(tmp_path):
    with pytest.raises(DefinitionError, match=f"field 'seeds': must be <= {MAX_SEEDS:,}, got 100000000"):
        suite_named(str(suite_file(tmp_path, seeds=100_000_000)))


def test_physics_on_a_task_without_physics_says_so(tmp_path):
    path = suite_file(tmp_path, task="catcher", extra="physics = { gravity = 12.0 }")
    with pytest.raises(DefinitionError) as info:
        suite_named(str(path))
    assert str(info.value) == (f"{path}: field 'settings[0].physics': task 'catcher' has no physics to set; physics "
                               "applies to cartpole tasks (pole_length, cart_mass, pole_mass, gravity, force_mag, tau)")
    assert suite_named(str(suite_file(tmp_path, task="catcher", extra="physics = {}"))).settings[0].physics == {}


@pytest.mark.parametrize("args, needle", [
    (["normal", "--seeds", "100000000"], "error: --seeds 100000000: at most 9,000 (a seed's environment seeds"),
    (["normal", "--seeds", "auto", "--max-seeds", "100000000"], "error: --max-seeds 100000000: at most 9,000"),
    (["FILE"], "field 'seeds': must be <= 9,000, got 100000000"),
])
def test_the_command_line_says_it_in_one_line(tmp_path, args, needle):
    args = [str(suite_file(tmp_path, seeds=100_000_000)) if a == "FILE" else a for a in args]
    assert_one_line_exit_2(cli("run", *args, "--dry-run", cwd=tmp_path, timeout=120), needle)


def test_physics_on_catcher_on_the_command_line(tmp_path):
    path = suite_file(tmp_path, task="catcher", extra="physics = { gravity = 12.0 }")
    assert_one_line_exit_2(cli("run", str(path), "--dry-run", cwd=tmp_path, timeout=120),
                           "task 'catcher' has no physics to set")
