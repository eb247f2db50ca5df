"""The declarative registry: tasks, methods and suites are TOML data files, validated on load.

- ``suites/config/tasks.toml``: environments, the paper's features, NIW grids, experts.
- ``suites/config/methods.toml``: methods (learner, guide, options); PPO hyperparameters per task in
  ``suites/config/hyperparams/ppo.toml``.
- ``suites/defs/<suite>.toml``: a suite = settings x methods x seeds, with budgets.

Any mistake is a :class:`DefinitionError` whose message names the file, the field and what is
allowed, so a bad definition stops the run before anything is trained.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from baselines.ppo import PPOConfig

HERE = Path(__file__).parent
DEFS_DIR = HERE / "defs"
CONFIG_DIR = HERE / "config"

LEARNERS = ("ppo", "expert", "knowledge")
GUIDES = ("none", "switch", "concat")
ESTIMATORS = ("mle", "bdeu")
THRESHOLD_SOURCES = ("niw", "paper")
ENVS = ("cartpole",)


class DefinitionError(Exception):
    """A definition file that cannot be used; the message is one line for the user."""


def _read(path: Path) -> dict:
    if not path.exists():
        raise DefinitionError(f"{path}: file not found")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise DefinitionError(f"{path}: not valid TOML ({exc})") from None


def _type_name(t) -> str:
    names = {int: "an integer", float: "a number", str: "a string", bool: "true/false", list: "a list",
             dict: "a table"}
    return names.get(t, t.__name__)


class _Fields:
    """Reads the fields of one TOML table, with errors that say where and what is allowed."""

    def __init__(self, path: Path, where: str, table: Any, allowed: tuple[str, ...]):
        self.path, self.where = path, where
        if not isinstance(table, dict):
            self.fail(where, f"must be a table, got {table!r}")
        unknown = sorted(set(table) - set(allowed))
        if unknown:
            self.fail(f"{where}.{unknown[0]}" if where else unknown[0],
                      f"unknown field; allowed: {', '.join(allowed)}")
        self.table = table

    def fail(self, name: str, problem: str):
        raise DefinitionError(f"{self.path}: field '{name}': {problem}")

    def name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def get(self, key: str, kind: type, default: Any = dataclasses.MISSING, choices: tuple | None = None,
            minimum: float | None = None):
        if key not in self.table:
            if default is dataclasses.MISSING:
                self.fail(self.name(key), "required field is missing")
            return default
        value = self.table[key]
        ok = isinstance(value, kind) and not (kind in (int, float) and isinstance(value, bool))
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value, ok = float(value), True
        if not ok:
            self.fail(self.name(key), f"must be {_type_name(kind)}, got {value!r}")
        if choices is not None and value not in choices:
            self.fail(self.name(key), f"{value!r} is not allowed; allowed: {', '.join(map(str, choices))}")
        if minimum is not None and value < minimum:
            self.fail(self.name(key), f"must be >= {minimum}, got {value!r}")
        return value


# ---------------------------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class Task:
    name: str
    env: str
    physics: dict
    obs_dim: int
    n_actions: int
    action_names: tuple[str, ...]
    expert: str
    demo_pairs: int
    solved_return: float
    max_episode_steps: int
    features: tuple[str, ...]
    feature_labels: tuple[str, ...]
    niw_grid: dict
    paper_thresholds: dict
    projection: tuple | None = None
    offset: tuple | None = None


TASK_FIELDS = ("env", "physics", "obs_dim", "n_actions", "action_names", "expert", "demo_pairs", "solved_return",
               "max_episode_steps", "features", "feature_labels", "niw_grid", "paper_thresholds", "projection",
               "offset")


def load_tasks(path: Path = CONFIG_DIR / "tasks.toml") -> dict[str, Task]:
    data = _read(path)
    tasks = {}
    for name, table in data.items():
        f = _Fields(path, name, table, TASK_FIELDS)
        features = tuple(f.get("features", list))
        grid = f.get("niw_grid", dict)
        paper = f.get("paper_thresholds", dict)
        for key, mapping in (("niw_grid", grid), ("paper_thresholds", paper)):
            if sorted(mapping) != sorted(features):
                f.fail(f"{name}.{key}", f"must have one entry per feature ({', '.join(features)})")
        labels = tuple(f.get("feature_labels", list, list(features)))
        if len(labels) != len(features):
            f.fail(f"{name}.feature_labels", "must have one label per feature")
        n_actions = f.get("n_actions", int, minimum=2)
        action_names = tuple(f.get("action_names", list, [str(a) for a in range(n_actions)]))
        if len(action_names) != n_actions:
            f.fail(f"{name}.action_names", f"must list {n_actions} names")
        projection = f.get("projection", list, None)
        offset = f.get("offset", list, None)
        tasks[name] = Task(
            name=name,
            env=f.get("env", str, choices=ENVS),
            physics=f.get("physics", dict, {}),
            obs_dim=f.get("obs_dim", int, minimum=1),
            n_actions=n_actions,
            action_names=action_names,
            expert=f.get("expert", str),
            demo_pairs=f.get("demo_pairs", int, minimum=1),
            solved_return=f.get("solved_return", float),
            max_episode_steps=f.get("max_episode_steps", int, minimum=1),
            features=features,
            feature_labels=labels,
            niw_grid={k: [float(v) for v in vals] for k, vals in grid.items()},
            paper_thresholds={k: float(v) for k, v in paper.items()},
            projection=None if projection is None else tuple(tuple(r) for r in projection),
            offset=None if offset is None else tuple(offset),
        )
    return tasks


# ---------------------------------------------------------------------------------------------- methods
@dataclass(frozen=True)
class Method:
    name: str
    learner: str
    label: str
    guide: str = "none"
    threshold: float = 0.8
    estimator: str = "mle"
    thresholds: str = "niw"
    params: dict = field(default_factory=dict)
    eval_episodes: int = 100
    description: str = ""

    @property
    def needs_knowledge(self) -> bool:
        return self.guide != "none" or self.learner == "knowledge"

    @property
    def trains(self) -> bool:
        return self.learner == "ppo"


METHOD_FIELDS = ("learner", "label", "guide", "threshold", "knowledge", "params", "eval_episodes", "description")
PPO_FIELDS = tuple(f.name for f in dataclasses.fields(PPOConfig))


def _check_ppo_params(path: Path, where: str, params: dict) -> dict:
    f = _Fields(path, where, params, PPO_FIELDS)
    defaults = PPOConfig()
    out = {}
    for key in params:
        default = getattr(defaults, key)
        out[key] = f.get(key, type(default))
    try:
        PPOConfig(**out)
    except ValueError as exc:
        raise DefinitionError(f"{path}: field '{where}': {exc}") from None
    return out


def load_methods(path: Path = CONFIG_DIR / "methods.toml") -> dict[str, Method]:
    data = _read(path)
    methods = {}
    for name, table in data.items():
        f = _Fields(path, name, table, METHOD_FIELDS)
        knowledge = _Fields(path, f"{name}.knowledge", table.get("knowledge", {}), ("estimator", "thresholds"))
        learner = f.get("learner", str, choices=LEARNERS)
        methods[name] = Method(
            name=name,
            learner=learner,
            label=f.get("label", str, name),
            guide=f.get("guide", str, "none", choices=GUIDES),
            threshold=f.get("threshold", float, 0.8, minimum=0.0),
            estimator=knowledge.get("estimator", str, "mle", choices=ESTIMATORS),
            thresholds=knowledge.get("thresholds", str, "niw", choices=THRESHOLD_SOURCES),
            params=_check_ppo_params(path, f"{name}.params", f.get("params", dict, {})),
            eval_episodes=f.get("eval_episodes", int, 100, minimum=1),
            description=f.get("description", str, ""),
        )
        if learner != "ppo" and methods[name].guide != "none":
            f.fail(f"{name}.guide", "only the ppo learner takes a guide")
    return methods


def load_hyperparams(path: Path = CONFIG_DIR / "hyperparams" / "ppo.toml") -> dict[str, dict]:
    """PPO hyperparameters keyed by task (rl-zoo style)."""
    data = _read(path)
    return {task: _check_ppo_params(path, task, table) for task, table in data.items()}


# ---------------------------------------------------------------------------------------------- suites
@dataclass(frozen=True)
class Setting:
    name: str
    task: str
    episodes: int
    physics: dict = field(default_factory=dict)
    figure: str = ""


@dataclass(frozen=True)
class Suite:
    name: str
    path: Path
    description: str
    seeds: int
    methods: tuple[str, ...]
    settings: tuple[Setting, ...]
    smoke_seeds: int
    smoke_episodes: int
    smoke_params: dict

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["path"] = self.path.name
        return out


SUITE_FIELDS = ("description", "seeds", "methods", "settings", "smoke")
SETTING_FIELDS = ("name", "task", "episodes", "physics", "figure")
SMOKE_FIELDS = ("seeds", "episodes", "params")
PHYSICS_FIELDS = ("pole_length", "cart_mass")


def list_suites() -> list[str]:
    return sorted(p.stem for p in DEFS_DIR.glob("*.toml"))


def load_suite(name: str, path: Path | None = None) -> Suite:
    """Load and validate a suite; unknown names list the suites that exist."""
    if path is None:
        if name not in list_suites():
            raise DefinitionError(f"unknown suite {name!r}; available: {', '.join(list_suites())}")
        path = DEFS_DIR / f"{name}.toml"
    data = _read(path)
    tasks, methods = load_tasks(), load_methods()
    f = _Fields(path, "", data, SUITE_FIELDS)
    method_names = f.get("methods", list)
    for i, m in enumerate(method_names):
        if m not in methods:
            f.fail(f"methods[{i}]", f"unknown method {m!r}; allowed: {', '.join(methods)}")
    if len(set(method_names)) != len(method_names):
        f.fail("methods", "lists a method twice")
    raw_settings = f.get("settings", list)
    if not raw_settings:
        f.fail("settings", "at least one setting is needed")
    settings = []
    for i, table in enumerate(raw_settings):
        s = _Fields(path, f"settings[{i}]", table, SETTING_FIELDS)
        task = s.get("task", str, choices=tuple(tasks))
        physics = s.get("physics", dict, {})
        p = _Fields(path, f"settings[{i}].physics", physics, PHYSICS_FIELDS)
        physics = {k: p.get(k, float, minimum=1e-6) for k in physics}
        settings.append(Setting(
            name=s.get("name", str),
            task=task,
            episodes=s.get("episodes", int, minimum=1),
            physics={**tasks[task].physics, **physics},
            figure=s.get("figure", str, ""),
        ))
    names = [s.name for s in settings]
    if len(set(names)) != len(names):
        f.fail("settings", f"setting names must be unique, got {names}")
    smoke = _Fields(path, "smoke", f.get("smoke", dict, {}), SMOKE_FIELDS)
    return Suite(
        name=path.stem,
        path=path,
        description=f.get("description", str, ""),
        seeds=f.get("seeds", int, 5, minimum=1),
        methods=tuple(method_names),
        settings=tuple(settings),
        smoke_seeds=smoke.get("seeds", int, 1, minimum=1),
        smoke_episodes=smoke.get("episodes", int, 20, minimum=1),
        smoke_params=_check_ppo_params(path, "smoke.params", smoke.get("params", dict, {})),
    )
