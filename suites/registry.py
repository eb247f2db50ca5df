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


HERE = Path(__file__).parent
DEFS_DIR = HERE / "defs"
CONFIG_DIR = HERE / "config"

# learner -> the config dataclass its `params` are checked against ("module:Class")
LEARNER_CONFIGS = {
    "ppo": "baselines.ppo:PPOConfig",
    "ppo_finetune": "baselines.ppo:PPOConfig",
    "dqfd": "baselines.dqfd:DQfDConfig",
    "bc": "baselines.bc:BCConfig",
    "expert": None,
    "knowledge": None,
}
LEARNERS = tuple(LEARNER_CONFIGS)
TRAINING_LEARNERS = ("ppo", "ppo_finetune", "dqfd")  # learning curves; the others are flat lines
GUIDES = ("none", "switch", "concat")
ESTIMATORS = ("mle", "bdeu")
THRESHOLD_SOURCES = ("niw", "paper")
ENVS = ("cartpole", "catcher", "flappybird")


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
    env_kwargs: dict = field(default_factory=dict)
    action_order: tuple[int, ...] | None = None  # actions listed left to right, when not 0..n-1

    def physical_rank(self, actions):
        """Action indices -> their rank in the physical order (the NIW distance needs that order)."""
        import numpy as np

        if self.action_order is None:
            return np.asarray(actions)
        rank = np.empty(self.n_actions, dtype=np.int64)
        rank[list(self.action_order)] = np.arange(self.n_actions)
        return rank[np.asarray(actions)]


TASK_FIELDS = ("env", "physics", "obs_dim", "n_actions", "action_names", "expert", "demo_pairs", "solved_return",
               "max_episode_steps", "features", "feature_labels", "niw_grid", "paper_thresholds", "projection",
               "offset", "env_kwargs", "action_order")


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
        order = f.get("action_order", list, None)
        if order is not None and sorted(order) != list(range(n_actions)):
            f.fail(f"{name}.action_order", f"must be a permutation of 0..{n_actions - 1}")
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
            env_kwargs=f.get("env_kwargs", dict, {}),
            action_order=None if order is None else tuple(order),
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
    pretrain_episodes: int = 0
    max_episodes: int | None = None  # caps the setting's episode budget for this method (cost)
    description: str = ""

    @property
    def needs_knowledge(self) -> bool:
        return self.guide != "none" or self.learner == "knowledge"

    @property
    def needs_demos(self) -> bool:
        return self.needs_knowledge or self.learner in ("dqfd", "bc")

    @property
    def trains(self) -> bool:
        return self.learner in TRAINING_LEARNERS


METHOD_FIELDS = ("learner", "label", "guide", "threshold", "knowledge", "params", "eval_episodes",
                 "pretrain_episodes", "max_episodes", "description")


def config_class(learner: str):
    """The config dataclass of a learner (imported on demand: DQfD and BC pull in more code)."""
    import importlib

    module, name = LEARNER_CONFIGS[learner].split(":")
    return getattr(importlib.import_module(module), name)


def _check_params(path: Path, where: str, params: dict, learner: str = "ppo") -> dict:
    """Hyperparameters must be fields of the learner's config, of the default's type."""
    if LEARNER_CONFIGS.get(learner) is None:
        if params:
            raise DefinitionError(f"{path}: field '{where}': the {learner} learner takes no params")
        return {}
    cls = config_class(learner)
    defaults = cls()
    f = _Fields(path, where, params, tuple(x.name for x in dataclasses.fields(cls)))
    out = {key: f.get(key, type(getattr(defaults, key))) for key in params}
    try:
        cls(**out)
    except (ValueError, TypeError) as exc:
        raise DefinitionError(f"{path}: field '{where}': {exc}") from None
    return out


def _check_ppo_params(path: Path, where: str, params: dict) -> dict:
    return _check_params(path, where, params, "ppo")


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
            params=_check_params(path, f"{name}.params", f.get("params", dict, {}), learner),
            eval_episodes=f.get("eval_episodes", int, 100, minimum=1),
            pretrain_episodes=f.get("pretrain_episodes", int, 0, minimum=0),
            max_episodes=f.get("max_episodes", int, None, minimum=1),
            description=f.get("description", str, ""),
        )
        if learner != "ppo" and methods[name].guide != "none":
            f.fail(f"{name}.guide", "only the ppo learner takes a guide")
        if (learner == "ppo_finetune") != (methods[name].pretrain_episodes > 0):
            f.fail(f"{name}.pretrain_episodes", "a positive count is needed by, and only by, ppo_finetune")
    return methods


def load_hyperparams(learner: str = "ppo") -> dict[str, dict]:
    """A learner's hyperparameters keyed by task (rl-zoo style): config/hyperparams/<learner>.toml."""
    family = "ppo" if learner == "ppo_finetune" else learner
    path = CONFIG_DIR / "hyperparams" / f"{family}.toml"
    if LEARNER_CONFIGS.get(family) is None or not path.exists():
        return {}
    data = _read(path)
    return {task: _check_params(path, task, table, family) for task, table in data.items()}


# ---------------------------------------------------------------------------------------------- suites
def noise_setting_name(setting: str, phi: float) -> str:
    """The setting name of a noise setting's evaluation rows at one noise level."""
    return f"{setting}_phi{phi:.2f}"


@dataclass(frozen=True)
class Setting:
    """One experimental condition: a task, the MDP the agent learns in, and how it is measured.

    ``physics`` is the MDP the agent learns and is evaluated in; ``source_physics`` is where the
    demonstrations (and PPO-finetune's pre-training) come from: equal except in generalization.
    """

    name: str
    task: str
    episodes: int
    methods: tuple[str, ...]
    physics: dict = field(default_factory=dict)
    source_physics: dict = field(default_factory=dict)
    figure: str = ""
    sparse_T: int | None = None  # sparse reward: the sum of the last T rewards every T steps
    sparse_flush: bool = False  # deliver the partial window at episode end (not the paper's wording)
    noise: tuple[float, ...] = ()  # Phi values: trained without noise, evaluated with o = s + zeta
    noise_rollouts: int = 500
    suite: str = ""  # the suite file that defined it (differs from the run's suite in `all`)

    def noise_setting(self, phi: float) -> str:
        """The setting name of the evaluation rows at one noise level."""
        return noise_setting_name(self.name, phi)


@dataclass(frozen=True)
class Suite:
    name: str
    path: Path
    description: str
    seeds: int
    settings: tuple[Setting, ...]
    smoke_seeds: int
    smoke_episodes: int
    smoke_params: dict
    smoke_noise_rollouts: int = 20

    @property
    def methods(self) -> tuple[str, ...]:
        seen: dict[str, None] = {}
        for s in self.settings:
            seen.update(dict.fromkeys(s.methods))
        return tuple(seen)

    @property
    def n_trials(self) -> int:
        return self.seeds * sum(len(s.methods) for s in self.settings)

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["path"] = self.path.name
        return out


SUITE_FIELDS = ("description", "seeds", "methods", "settings", "smoke", "include")
SETTING_FIELDS = ("name", "task", "episodes", "physics", "source_physics", "figure", "methods", "reward", "noise")
SMOKE_FIELDS = ("seeds", "episodes", "params", "noise_rollouts")
PHYSICS_FIELDS = ("pole_length", "cart_mass")


def list_suites() -> list[str]:
    return sorted(p.stem for p in DEFS_DIR.glob("*.toml"))


def _physics(path: Path, where: str, table: Any, task: Task) -> dict:
    p = _Fields(path, where, table, PHYSICS_FIELDS if task.env == "cartpole" else ())
    return {**task.physics, **{k: p.get(k, float, minimum=1e-6) for k in table}}


def _method_list(f: _Fields, key: str, names: Any, methods: dict) -> tuple[str, ...]:
    if not isinstance(names, list) or not names:
        f.fail(f.name(key), "must be a non-empty list of method names")
    for i, m in enumerate(names):
        if m not in methods:
            f.fail(f"{f.name(key)}[{i}]", f"unknown method {m!r}; allowed: {', '.join(methods)}")
    if len(set(names)) != len(names):
        f.fail(f.name(key), "lists a method twice")
    return tuple(names)


def _setting(path: Path, i: int, table: Any, suite_methods: tuple | None, tasks: dict, methods: dict,
             suite_name: str) -> Setting:
    s = _Fields(path, f"settings[{i}]", table, SETTING_FIELDS)
    task = tasks[s.get("task", str, choices=tuple(tasks))]
    physics = _physics(path, f"settings[{i}].physics", s.get("physics", dict, {}), task)
    source = _physics(path, f"settings[{i}].source_physics", s.get("source_physics", dict, {}), task)
    if "methods" in table:
        names = _method_list(s, "methods", table["methods"], methods)
    elif suite_methods:
        names = suite_methods
    else:
        s.fail(f"settings[{i}].methods", "required (the suite lists no default methods)")
    reward = _Fields(path, f"settings[{i}].reward", s.get("reward", dict, {}), ("sparse_T", "flush"))
    noise = _Fields(path, f"settings[{i}].noise", s.get("noise", dict, {}), ("phi", "rollouts"))
    phis = noise.get("phi", list, [])
    for j, phi in enumerate(phis):
        if isinstance(phi, bool) or not isinstance(phi, (int, float)) or phi < 0:
            noise.fail(f"settings[{i}].noise.phi[{j}]", f"must be a number >= 0, got {phi!r}")
    if phis and task.env != "cartpole":
        noise.fail(f"settings[{i}].noise", "the batched noise evaluation supports the cartpole task only")
    return Setting(
        name=s.get("name", str),
        task=task.name,
        episodes=s.get("episodes", int, minimum=1),
        methods=names,
        physics=physics,
        source_physics=source if "source_physics" in table else physics,
        figure=s.get("figure", str, ""),
        sparse_T=reward.get("sparse_T", int, None, minimum=1),
        sparse_flush=reward.get("flush", bool, False),
        noise=tuple(float(p) for p in phis),
        noise_rollouts=noise.get("rollouts", int, 500, minimum=1),
        suite=suite_name,
    )


def load_suite(name: str, path: Path | None = None) -> Suite:
    """Load and validate a suite; unknown names list the suites that exist.

    A suite either lists its own ``settings`` or ``include``s other suites (``all``), whose
    settings keep their own methods and budgets.
    """
    if path is None:
        if name not in list_suites():
            raise DefinitionError(f"unknown suite {name!r}; available: {', '.join(list_suites())}")
        path = DEFS_DIR / f"{name}.toml"
    data = _read(path)
    tasks, methods = load_tasks(), load_methods()
    f = _Fields(path, "", data, SUITE_FIELDS)
    suite_methods = _method_list(f, "methods", data["methods"], methods) if "methods" in data else None
    settings: list[Setting] = []
    if "include" in data:
        if "settings" in data:
            f.fail("include", "a suite has either settings or include, not both")
        for j, other in enumerate(f.get("include", list)):
            if other not in list_suites() or other == path.stem:
                f.fail(f"include[{j}]", f"unknown suite {other!r}; allowed: "
                       + ", ".join(n for n in list_suites() if n != path.stem))
            settings.extend(load_suite(other).settings)
    else:
        raw = f.get("settings", list)
        if not raw:
            f.fail("settings", "at least one setting is needed")
        settings = [_setting(path, i, t, suite_methods, tasks, methods, path.stem) for i, t in enumerate(raw)]
    names = [s.name for s in settings] + [s.noise_setting(p) for s in settings for p in s.noise]
    if len(set(names)) != len(names):
        f.fail("settings", f"setting names must be unique, got {names}")
    smoke = _Fields(path, "smoke", f.get("smoke", dict, {}), SMOKE_FIELDS)
    return Suite(
        name=path.stem,
        path=path,
        description=f.get("description", str, ""),
        seeds=f.get("seeds", int, 5, minimum=1),
        settings=tuple(settings),
        smoke_seeds=smoke.get("seeds", int, 1, minimum=1),
        smoke_episodes=smoke.get("episodes", int, 20, minimum=1),
        smoke_params=_check_ppo_params(path, "smoke.params", smoke.get("params", dict, {})),
        smoke_noise_rollouts=smoke.get("noise_rollouts", int, 20, minimum=1),
    )
