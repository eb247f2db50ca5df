"""One door for a task: an env kind is one module (``suites/envs/<name>.py`` defining ``ENV``, or a
user's ``package.module``) plus a ``tasks.toml`` entry, and no other Python file names a task or env."""

import ast
import json
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from test_cli import cli

from suites.definition.registry import DefinitionError, load_tasks, read_definitions
from suites.definition.schema import read_file
from suites.envs import EnvKind, UnknownEnvError, builtin_envs, env_kind, make_env

ROOT = Path(__file__).resolve().parent.parent
SCANNED = ("suites", "rlbnk", "rlbnk_baselines")
DOOR = ROOT / "suites" / "envs"


def builtin_names() -> set[str]:
    """The tasks of the package's tasks.toml and the env kinds they name."""
    tables = read_file(ROOT / "suites" / "config" / "tasks.toml")
    return set(tables) | {t["env"] for t in tables.values() if "env" in t} | set(builtin_envs())


def docstrings(tree: ast.AST) -> set[int]:
    """The ids of the string constants that are docstrings (of the module, a class, a function)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                out.add(id(first.value))
    return out


def named_in(path: Path, names: set[str]) -> list[str]:
    """``file:line 'name'`` for each string literal of ``path`` that is one of ``names`` (docstrings aside)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    skip = docstrings(tree)
    where = path.relative_to(ROOT) if ROOT in path.parents else path.name
    return [f"{where}:{node.lineno} {node.value!r}" for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in names
            and id(node) not in skip]


def offenders(names: set[str]) -> list[str]:
    found = []
    for top in SCANNED:
        for path in sorted((ROOT / top).rglob("*.py")):
            if DOOR not in path.parents:
                found += named_in(path, names)
    return found


def test_no_python_file_outside_suites_envs_names_a_task_or_env():
    names = builtin_names()
    assert {"cartpole", "cartpole_v0", "catcher", "flappybird"} <= names
    assert offenders(names) == []


def test_the_scan_sees_a_name_but_not_a_docstring_or_comment(tmp_path):
    path = tmp_path / "probe.py"
    path.write_text('"""Mentions "catcher" in a docstring."""\n# x = "catcher"\n\n\ndef f():\n'
                    '    """and "flappybird" here."""\n    return {"task": \'catcher\', "x": f"{1}-cartpole"}\n')
    assert named_in(path, builtin_names()) == ["probe.py:7 'catcher'"]


def test_the_built_in_env_kinds_are_found_by_their_modules():
    assert builtin_envs() == ("cartpole", "catcher", "flappybird")
    tasks = load_tasks()
    for task in tasks.values():
        assert isinstance(task.kind, EnvKind) and task.kind is env_kind(task.env)
    assert tasks["cartpole"].max_return == 500.0 and tasks["cartpole_v0"].max_return == 200.0
    assert tasks["catcher"].max_return is None and not env_kind("flappybird").physics
    assert env_kind("cartpole").vector is not None and env_kind("catcher").vector is None
    assert [t.paper_table for t in map(tasks.get, ("cartpole", "catcher", "flappybird"))] == [
        "Table 2", "Table 3", "Table 4"]


@pytest.mark.parametrize("env, why", [("cartpol", "no module suites.envs.cartpol"),
                                      ("no_such_package.corridor", "no module no_such_package.corridor"),
                                      ("vector", "module suites.envs.vector defines no ENV")])
def test_an_unknown_env_is_one_line_naming_the_allowed_ones(env, why):
    with pytest.raises(UnknownEnvError) as info:
        env_kind(env)
    message = str(info.value)
    assert "\n" not in message and why in message and "allowed: cartpole, catcher, flappybird" in message


def test_a_task_with_an_unknown_env_fails_on_load_naming_the_field(tmp_path):
    (tmp_path / "suite.toml").write_text("seeds = 1\n")
    (tmp_path / "tasks.toml").write_text('[cartpole]\nenv = "cartpol"\n')
    with pytest.raises(DefinitionError) as info:
        read_definitions(tmp_path / "suite.toml")
    assert str(info.value).startswith(f"{tmp_path / 'tasks.toml'}: field 'cartpole.env': 'cartpol' is not allowed")


# A toy env kind of the user's own: a corridor of LENGTH cells, the agent starting at 0, action 1 steps
# right and 0 left; reaching the end pays 1 and ends the episode, every other step pays 0.
CORRIDOR = '''
import gymnasium as gym
import numpy as np

from suites.envs.kind import EnvKind

LENGTH = 4


class Corridor(gym.Env):
    def __init__(self, max_steps):
        self.observation_space = gym.spaces.Box(0.0, float(LENGTH), (1,), np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.max_steps, self.position, self.t = max_steps, 0, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position, self.t = 0, 0
        return np.array([self.position], dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        self.position = max(0, self.position + (1 if int(action) == 1 else -1))
        done = self.position >= LENGTH
        return (np.array([self.position], dtype=np.float32), float(done), done,
                self.t >= self.max_steps and not done, {})


def go_right(obs):
    return 1


def make(task, physics):
    return Corridor(task.max_episode_steps)


ENV = EnvKind(make=make, controllers={"controller": "toyenvs.corridor:go_right"})
'''

TOY_TASKS = """
[corridor]
env = "toyenvs.corridor"       # the module of the folder's own package
obs_dim = 1
n_actions = 2
action_names = ["left", "right"]
expert = "controller"          # toyenvs.corridor's ENV declares it
demo_pairs = 20
solved_return = 1
max_episode_steps = 12
features = ["position"]
niw_grid = { position = [1, 2] }
paper_thresholds = { position = 2 }
"""

TOY_SUITE = """
description = "a toy task of my own, through the door alone"
seeds = 1
methods = ["ppo", "expert"]

[[settings]]
name = "corridor"
task = "corridor"
episodes = 6

[smoke]
seeds = 1
episodes = 6
params = { update_timestep = 24 }
"""


def toy_folder(tmp_path: Path) -> Path:
    where = tmp_path / "mine"
    (where / "toyenvs").mkdir(parents=True)
    (where / "toyenvs" / "__init__.py").write_text("")
    (where / "toyenvs" / "corridor.py").write_text(textwrap.dedent(CORRIDOR))
    (where / "tasks.toml").write_text(textwrap.dedent(TOY_TASKS))
    (where / "toy.toml").write_text(textwrap.dedent(TOY_SUITE))
    return where / "toy.toml"


def test_a_users_env_kind_is_found_by_its_module_path(tmp_path):
    from suites.definition.registry import extended
    from suites.experts import available, load_expert

    definitions = read_definitions(toy_folder(tmp_path))  # puts the folder on sys.path
    with extended(definitions):
        task = load_tasks()["corridor"]
    assert task.env == "toyenvs.corridor" and task.max_return is None
    env = make_env(task)
    obs, _ = env.reset(seed=0)
    policy, meta = load_expert(task.env, "controller")
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total, done = total + reward, terminated or truncated
    assert total == 1.0 and obs[0] == 4.0 and available(task.env) == ["controller"]
    assert meta == {"kind": "controller", "task": "toyenvs.corridor"}


@pytest.mark.slow
def test_a_toy_task_runs_through_the_door_alone(tmp_path):
    path = toy_folder(tmp_path)
    run_dir = tmp_path / "run"
    out = cli("run", str(path), "--smoke", "--seeds", "1", "--num-cpus", "1", "--out", str(run_dir),
              "--cache-dir", str(tmp_path / "cache"), cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    records = pd.read_parquet(run_dir / "records.parquet")
    assert set(records["setting"]) == {"corridor"} and set(records["method"]) == {"ppo", "expert"}
    assert len(records) > 0 and records["length"].max() <= 12
    expert = records[records["method"] == "expert"]
    assert (expert["true_return"] == 1.0).all() and (expert["length"] == 4).all()  # go right: 4 steps
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["suite"]["definitions"]["tasks"]["tables"]["corridor"]["env"] == "toyenvs.corridor"
