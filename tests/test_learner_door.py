"""One door for a learner: a module of suites/learners plus a methods.toml entry, and nothing else
names it. The toy learner comes in through that door alone and runs a smoke suite."""

import ast
import filecmp
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import suites
from suites import learners
from suites.definition.registry import load_methods

PACKAGE = Path(suites.__file__).parent
CODE = [p for top in ("suites", "rlbnk", "rlbnk_baselines")
        for p in sorted((PACKAGE.parent / top).rglob("*.py")) if "learners" not in p.relative_to(PACKAGE.parent).parts]

TOY = '''"""A toy learner (the learner door's test): it always pushes left, and is recorded as training."""

import numpy as np

from suites.learners import Learner, Run


class Left:
    def act_batch(self, obs):
        return np.zeros(len(obs), dtype=np.int64)

    def decide_batch(self, obs):
        actions = self.act_batch(obs)
        return actions, np.zeros(len(actions), dtype=bool)


def records(block):
    from rlbnk_baselines.expert import evaluate

    policy, episodes = Left(), block.spec["episodes"]
    return Run("train", episodes, evaluate(policy.act_batch, block.env, episodes, block.seeds), lambda i: policy)


LEARNER = Learner(records, trains=True, speed="ppo")
'''
TOY_ENTRY = '''
[toy_left]
learner = "toy_left"
label = "Always left"
description = "A toy learner that always pushes left (the learner door's test)"
'''
SUITE = '''description = "The toy learner beside PPO"
seeds = 1
methods = ["toy_left", "ppo"]

[[settings]]
name = "cartpole"
task = "cartpole"
episodes = 100

[smoke]
seeds = 1
episodes = 6
params = { update_timestep = 200 }
'''


def test_every_learner_is_a_module_of_its_package():
    assert set(learners.names()) == {"bc", "dqfd", "expert", "knowledge", "ppo", "ppo_finetune"}
    assert {m.learner for m in load_methods().values() if not m.is_plugin} == set(learners.names())
    for name in learners.names():
        learner = learners.get(name)
        assert learner.speed in ("ppo", "dqfd", "eval")
        assert (learner.config_class() is None) == (learner.config is None)
    with pytest.raises(learners.UnknownLearner, match="'nope' is not allowed; allowed: bc, dqfd"):
        learners.get("nope")


def _learner_comparisons(path: Path, root: Path = PACKAGE.parent) -> list[str]:
    """``... learner ... == "dqfd"`` or ``in ("ppo", ...)``: a choice made on a built-in learner's name."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if not isinstance(node, ast.Compare):
            continue
        sides = [node.left, *node.comparators]
        names = {c.value for side in sides for c in ast.walk(side) if isinstance(c, ast.Constant)}
        about = " ".join(ast.unparse(side) for side in sides)
        if "learner" in about and names & set(learners.names()):
            found.append(f"{path.relative_to(root)}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_no_code_outside_the_learners_chooses_by_a_learners_name():
    assert len(CODE) > 100
    assert sum((_learner_comparisons(p) for p in CODE), []) == []


def test_a_choice_by_a_learners_name_is_found(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text('def f(method):\n    return method.learner in ("ppo", "ppo_finetune")\n')
    assert _learner_comparisons(bad, tmp_path) == ["bad.py:2: method.learner in ('ppo', 'ppo_finetune')"]


@pytest.mark.slow
def test_a_toy_learner_through_its_door_alone(tmp_path):
    """A copy of the package with one new module and one methods.toml entry (and no other change)
    runs a smoke suite of the toy learner beside PPO, from another folder."""
    copy = tmp_path / "pkg" / "suites"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "learners" / "toy_left.py").write_text(TOY)
    methods = copy / "config" / "methods.toml"
    methods.write_text(methods.read_text() + TOY_ENTRY)

    def changed(cmp: filecmp.dircmp, at: str = "") -> list[str]:
        out = [f"{at}{n} (new)" for n in cmp.left_only] + [f"{at}{n}" for n in cmp.diff_files]
        return out + sum((changed(sub, f"{at}{name}/") for name, sub in cmp.subdirs.items()), [])

    assert sorted(changed(filecmp.dircmp(copy, PACKAGE, ignore=["__pycache__"]))) == \
        ["config/methods.toml", "learners/toy_left.py (new)"]
    work = tmp_path / "work"
    work.mkdir()
    (work / "toy.toml").write_text(SUITE)
    env = {**os.environ, "PYTHONPATH": str(copy.parent)}
    env.pop("RLBNK_SUITE_RESULTS", None)
    got = subprocess.run([sys.executable, "-m", "suites", "run", "toy.toml", "--smoke", "--out", "out"], cwd=work,
                         env=env, capture_output=True, text=True, timeout=900)
    assert got.returncode == 0, got.stdout[-2000:] + got.stderr[-2000:]
    records = pd.read_parquet(work / "out" / "records.parquet")
    toy = records[records["method"] == "toy_left"]
    train = toy[toy["phase"] == "train"]
    assert list(train["episode"]) == list(range(1, 7))
    assert (train["length"] < 30).all()  # pushing left, the pole falls within a few dozen steps
    assert (toy["phase"] == "eval").any()  # the suite's greedy checkpoints ran its policy
    assert set(records["method"]) == {"toy_left", "ppo"}
