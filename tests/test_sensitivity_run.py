"""A small crossed suite through the runner and the report: every cell runs with its own
demonstrations and knowledge, per-seed demonstrations give each seed its own module, and the report
draws the sensitivity figures. (The shipped `sensitivity` suite is checked by its dry run: 500 trials.)"""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from suites.analysis.report import make_report
from suites.definition.registry import load_suite
from suites.execution.artifacts import demo_seed
from suites.execution.plan import plan
from suites.execution.runner import execute
from suites.store import demos as demo_files

ROOT = Path(__file__).resolve().parent.parent

SUITE = """
description = "a small sensitivity study"
seeds = 2
[[settings]]
name = "sens"
task = "cartpole"
episodes = 8
methods = ["ppo", "rlbnk_switch", "bc"]
[[settings]]
name = "sens"
task = "cartpole"
episodes = 8
methods = ["rlbnk_switch", "rlbnk_concat"]
cross = { expert = ["ppo", "ppo100"], demo_pairs = [150, 500] }
[[settings]]
name = "sens"
task = "cartpole"
episodes = 8
methods = ["rlbnk_switch"]
cross = { switch_threshold = [0.6, 0.95] }
[[settings]]
name = "sens"
task = "cartpole"
episodes = 8
methods = ["rlbnk_switch", "dqfd"]
cross = { demos = ["per_seed"], expert_epsilon = [0.3] }
[[settings]]
name = "sens_scaled"
task = "cartpole"
episodes = 8
obs_norm = "ranges"
methods = ["ppo", "rlbnk_concat", "dqfd", "bc"]
[smoke]
seeds = 2
episodes = 8
params = { update_timestep = 200 }
"""


@pytest.mark.slow
def test_a_crossed_suite_runs_and_reports(tmp_path):
    path = tmp_path / "mini.toml"
    path.write_text(textwrap.dedent(SUITE))
    suite = load_suite("mini", path)
    run_dir, failed = execute(plan(suite, smoke=True), tmp_path / "run", num_cpus=2, log=lambda *_: None)
    assert failed == []
    records = pd.read_parquet(run_dir / "records.parquet")
    for s in suite.settings:
        got = records[records["setting"] == s.name]
        assert set(got["method"]) == set(s.methods) and set(got["seed"]) == {0, 1}, s.name
    trials = json.loads((run_dir / "manifest.json").read_text())["trials"]
    knowledge = {tid: t["knowledge"] for tid, t in trials.items()}
    own = "sens-demosper_seed-eps0.3__rlbnk_switch__seed"
    assert knowledge[own + "0"] != knowledge[own + "1"]  # each seed its own demonstrations and module
    shared = "sens-expertppo100-pairs500__rlbnk_switch__seed"
    assert knowledge[shared + "0"] == knowledge[shared + "1"]
    demos = [demo_files.load(p).meta for p in (run_dir / "artifacts").glob("demos-*.npz")]
    assert {m["expert_info"]["kind"] for m in demos if m["expert"] == "ppo100"} == {"ppo100"}
    noisy = [m for m in demos if m.get("expert_epsilon") == 0.3]  # per seed: one set each, from its own seed
    assert sorted(m["seed"] for m in noisy) == [demo_seed(0), demo_seed(1)]
    report = make_report(run_dir, log=lambda *_: None).read_text()
    assert "## Sensitivity" in report and "### Where the Figure 7 (CartPole) claims hold" in report
    for png in ("fig_sensitivity_heatmaps.png", "fig_sensitivity_lambda.png"):
        assert (run_dir / "report" / png).exists()
    cells = pd.read_csv(run_dir / "report" / "sensitivity.csv")
    assert set(cells[cells["method"] == "rlbnk_switch"]["switch_threshold"]) == {0.6, 0.8, 0.95}


def test_the_shipped_sensitivity_suite_plans_its_cells():
    out = subprocess.run([sys.executable, "-m", "suites", "run", "sensitivity", "--dry-run"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("suite sensitivity: 490 trials")
    suite = load_suite("sensitivity")
    switch = [s for s in suite.settings if "rlbnk_switch" in s.methods]
    assert len({(s.expert, s.expert_epsilon, s.demo_pairs) for s in switch if s.switch_threshold is None
                and s.knowledge_thresholds is None and s.demos == "shared"}) == 6 * 4  # the grid, defaults included
    # no cell runs twice: every (method, resolved factor values) comes from one setting alone
    from suites.analysis.sensitivity import resolve
    from suites.definition.registry import load_methods, load_tasks

    methods, tasks = load_methods(), load_tasks()
    arms = [(m, tuple(resolve(s, methods[m], tasks[s["task"]]).items()))
            for s in suite.to_dict()["settings"] for m in s["methods"]]
    assert len(arms) == len(set(arms))
