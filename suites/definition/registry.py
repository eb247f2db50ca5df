"""The declarative registry: tasks, methods and suites are TOML data files, validated on load.

- ``suites/config/tasks.toml``: environments, the paper's features, NIW grids, experts.
- ``suites/config/methods.toml``: methods (learner, guide, options); a learner's hyperparameters
  are its config dataclass's defaults (``rlbnk_baselines.ppo.PPOConfig``...), overridden per task in
  ``suites/config/hyperparams/<learner>.toml`` and per method in its ``params``.
- ``suites/defs/<suite>.toml``: a suite = settings x methods x seeds, with budgets.

A suite file elsewhere (``run PATH``, :func:`suite_named`) may bring ``tasks.toml`` and
``methods.toml`` in its own folder: a table named like a built-in task or method overrides that
one's fields (merged over the built-in table, then validated), a new name adds one
(:func:`read_definitions`). Those tables travel with the suite as plain data (``Suite.definitions``,
the manifest, every trial spec), and :func:`extended` makes :func:`load_tasks` and
:func:`load_methods` return them merged in, wherever they run. A method may name a learner
plug-in, ``learner = "package.module:Factory"`` (:mod:`suites.definition.plugins`).

The dataclasses below are the schema (:mod:`suites.definition.schema` reads a table into them), so
any mistake is a :class:`DefinitionError` naming the file, the field and what is allowed, and a bad
definition stops the run before anything is trained.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import itertools
import json
import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from suites.definition import plugins
from suites.definition.schema import DefinitionError, Place, check_value, read_fields, read_file, rule, table_of
from suites.locations import CONFIG_DIR, DEFS_DIR  # noqa: F401 (re-exported: the registry's files)

__all__ = ["DefinitionError", "Task", "Method", "Setting", "Suite", "load_tasks", "load_methods", "load_suite",
           "list_suites", "load_hyperparams", "config_class", "noise_setting_name", "noise_names", "suite_named",
           "is_suite_path", "read_definitions", "extended", "definitions_digest", "MAX_SEEDS", "MAX_EPISODES",
           "MAX_TRIALS"]

USER_FILES = ("tasks", "methods")  # <kind>.toml next to a suite file: the user's tasks and methods

# learner -> the config dataclass its `params` are checked against ("module:Class")
LEARNER_CONFIGS = {
    "ppo": "rlbnk_baselines.configs:PPOConfig",
    "ppo_finetune": "rlbnk_baselines.configs:PPOConfig",
    "dqfd": "rlbnk_baselines.configs:DQfDConfig",
    "bc": "rlbnk_baselines.configs:BCConfig",
    "expert": None,
    "knowledge": None,
}
LEARNERS = tuple(LEARNER_CONFIGS)
TRAINING_LEARNERS = ("ppo", "ppo_finetune", "dqfd")  # learning curves; the others are flat lines
GUIDES = ("none", "switch", "concat")
ESTIMATORS = ("mle", "bdeu")
THRESHOLD_SOURCES = ("niw", "paper")
ENVS = ("cartpole", "catcher", "flappybird")
PHYSICS_FIELDS = ("pole_length", "cart_mass", "pole_mass", "gravity", "force_mag", "tau")  # suites.envs.cartpole.PHYSICS
# Limits of a plan, checked before it is built (building is linear in its trials):
MAX_SEEDS = 9_000  # a trial seed's environment seeds stay apart from every other seed's below it
# (the layout: suites.execution.trial's offsets)
MAX_EPISODES = 100_000  # per trial: a seed's records are held in memory until the seed finishes
MAX_TRIALS = 100_000  # settings x methods x seeds: the manifest keeps one entry per trial
DEMO_PROTOCOLS = ("greedy", "sampled", "short", "training")  # how the demonstrations are collected
# (suites.execution.demos): the expert greedy; sampling its policy (a controller's is deterministic);
# greedy in episodes of SHORT_EPISODE steps; the last pairs of the suite's PPO while it trains on the task
DEMO_MODES = ("shared", "per_seed")  # one demonstration set for all seeds (the paper) or one per seed
OBS_NORMS = ("none", "ranges")  # network inputs: raw, or each coordinate mapped from the task's obs range to [-1, 1]
# setting fields a `cross` table may vary; the short names make the generated setting names
CROSS_FIELDS = {"expert": "expert", "expert_epsilon": "eps", "demo_pairs": "pairs", "demo_protocol": "protocol",
                "demos": "demos",
                "switch_threshold": "lambda", "knowledge_thresholds": "thresholds", "obs_norm": "obsnorm"}


# ------------------------------------------------------------------------------ the user's definitions
_ACTIVE: list[dict] = []  # the definitions in effect (see extended), innermost last


@contextmanager
def extended(definitions: dict | None):
    """Inside, :func:`load_tasks` and :func:`load_methods` (of the package files) return the user's
    tables of ``definitions`` (:func:`read_definitions`) merged in; None or {} changes nothing.

    Nestable (an empty one keeps the outer one's); the suite file's folder stays on ``sys.path``
    afterwards (its plug-ins stay imported)."""
    if not definitions:
        yield
        return
    plugins.add_to_path(definitions.get("folder"))
    _ACTIVE.append(definitions)
    try:
        yield
    finally:
        _ACTIVE.pop()


def _definitions(given: dict | None) -> dict:
    return given if given is not None else (_ACTIVE[-1] if _ACTIVE else {})


def _merged(data: dict, path: Path, user: dict | None) -> dict[str, Path]:
    """Merge the user's tables of one kind into ``data`` (in place): a built-in name's fields are
    overridden one by one, a new name is added. Returns the file each table's errors name."""
    origin = dict.fromkeys(data, path)
    if user:
        for name, table in user["tables"].items():
            base = data.get(name)
            data[name] = {**base, **table} if isinstance(base, dict) and isinstance(table, dict) else table
            origin[name] = Path(user["file"])
    return origin


def definitions_digest(definitions: dict) -> str:
    """A hash of the user's tables (not of where they lie): what a resumed run must agree on."""
    tables = {kind: (definitions.get(kind) or {}).get("tables", {}) for kind in USER_FILES}
    return hashlib.sha256(json.dumps(tables, sort_keys=True, default=str).encode()).hexdigest()[:16]


def read_definitions(suite_path: Path) -> dict:
    """The user's definitions of a suite file: ``tasks.toml`` and ``methods.toml`` in its folder
    (each optional) as plain tables, validated now (errors name those files), with what each
    plug-in learner needs, read by importing it once (the folder is put on ``sys.path``)."""
    suite_path = Path(suite_path).resolve()
    folder = suite_path.parent
    out: dict = {"file": str(suite_path), "folder": str(folder)}
    for kind in USER_FILES:
        path = folder / f"{kind}.toml"
        if path.exists():
            out[kind] = {"file": str(path), "tables": read_file(path)}
    plugins.add_to_path(out["folder"])
    found = {}
    for name, table in (out.get("methods") or {}).get("tables", {}).items():
        learner = table.get("learner") if isinstance(table, dict) else None
        if isinstance(learner, str) and plugins.is_plugin(learner) and learner not in found:
            try:
                found[learner] = plugins.plugin_info(learner)
            except plugins.PluginError as exc:
                Place(Path(out["methods"]["file"]), name).fail_here("learner", str(exc))
    out["plugins"] = found
    load_tasks(definitions=out)  # every mistake now, before anything runs
    load_methods(definitions=out)
    return out


# ---------------------------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class Task:
    name: str = field(metadata=rule(read=False))
    env: str = field(metadata=rule(choices=ENVS))
    obs_dim: int = field(metadata=rule(minimum=1))
    n_actions: int = field(metadata=rule(minimum=2))
    expert: str
    demo_pairs: int = field(metadata=rule(minimum=1))
    solved_return: float
    max_episode_steps: int = field(metadata=rule(minimum=1))
    features: tuple[str, ...]
    niw_grid: dict
    paper_thresholds: dict
    physics: dict = field(default_factory=dict)
    action_names: tuple[str, ...] = ()  # default: "0", "1", ...
    feature_labels: tuple[str, ...] = ()  # default: the feature names
    projection: tuple | None = None
    offset: tuple | None = None
    env_kwargs: dict = field(default_factory=dict)
    action_order: tuple[int, ...] | None = None  # actions listed left to right, when not 0..n-1
    obs_low: tuple[float, ...] | None = None  # the observation ranges obs_norm = "ranges" maps to [-1, 1]
    obs_high: tuple[float, ...] | None = None
    variant_of: str = ""  # a variant of another task (CartPole-v0 of CartPole-v1): that task's fields, changed
    paper_niw: dict = field(default_factory=dict)  # the paper's NIW over niw_grid (Tables 2-4), per feature
    demo_protocol: str = field(default="greedy", metadata=rule(choices=DEMO_PROTOCOLS))  # the settings' default
    demo_training_episodes: int = field(default=1000, metadata=rule(minimum=1))  # demo_protocol = "training"

    @property
    def max_return(self) -> float | None:
        """The largest return an episode can have: CartPole pays 1 a step up to its step limit;
        the PLE games have no fixed ceiling (None)."""
        return float(self.max_episode_steps) if self.env == "cartpole" else None

    def physical_rank(self, actions):
        """Action indices -> their rank in the physical order (the NIW distance needs that order)."""
        import numpy as np

        if self.action_order is None:
            return np.asarray(actions)
        rank = np.empty(self.n_actions, dtype=np.int64)
        rank[list(self.action_order)] = np.arange(self.n_actions)
        return rank[np.asarray(actions)]


def _task(place: Place, name: str, table: Any) -> Task:
    values = read_fields(Task, place, table, given={"name": name})
    features = values["features"]
    for key in ("niw_grid", "paper_thresholds"):
        if sorted(values[key]) != sorted(features):
            place.fail_here(key, f"must have one entry per feature ({', '.join(features)})")
    values["niw_grid"] = {k: [float(v) for v in vals] for k, vals in values["niw_grid"].items()}
    values["paper_thresholds"] = {k: float(v) for k, v in values["paper_thresholds"].items()}
    paper_niw = values.get("paper_niw") or {}
    for k, row in paper_niw.items():
        if k not in values["niw_grid"] or len(row) != len(values["niw_grid"][k]):
            place.fail_here("paper_niw", f"{k!r}: one value per threshold of niw_grid.{k}")
    values["paper_niw"] = {k: [float(v) for v in row] for k, row in paper_niw.items()}
    labels = values.setdefault("feature_labels", features) or features
    if len(labels) != len(features):
        place.fail_here("feature_labels", "must have one label per feature")
    values["feature_labels"] = labels
    n = values["n_actions"]
    names = values.get("action_names") or tuple(str(a) for a in range(n))
    if len(names) != n:
        place.fail_here("action_names", f"must list {n} names")
    values["action_names"] = names
    order = values.get("action_order")
    if order is not None and sorted(order) != list(range(n)):
        place.fail_here("action_order", f"must be a permutation of 0..{n - 1}")
    for key in ("projection", "offset"):
        if values.get(key) is not None:
            values[key] = tuple(tuple(r) if isinstance(r, list) else r for r in values[key])
    low, high = values.get("obs_low"), values.get("obs_high")
    if (low is None) != (high is None):
        place.fail_here("obs_low", "obs_low and obs_high come together")
    if low is not None:
        for key, v in (("obs_low", low), ("obs_high", high)):
            if len(v) != values["obs_dim"]:
                place.fail_here(key, f"must list {values['obs_dim']} numbers (obs_dim)")
        bad = [i for i, (a, b) in enumerate(zip(low, high)) if not (math.isfinite(a) and math.isfinite(b) and b > a)]
        if bad:
            place.fail_here("obs_high", f"must be finite and above obs_low, not at index {bad[0]}")
    return Task(**values)


def load_tasks(path: Path = CONFIG_DIR / "tasks.toml", definitions: dict | None = None) -> dict[str, Task]:
    """The tasks of ``path``; those of the package's ``tasks.toml`` with the user's tasks merged in (of
    ``definitions``, else of the innermost :func:`extended`)."""
    data = read_file(path)
    package = Path(path) == CONFIG_DIR / "tasks.toml"
    origin = _merged(data, path, _definitions(definitions).get("tasks") if package else None)
    bases = [n for n, t in data.items() if not (isinstance(t, dict) and "variant_of" in t)]
    tables = {}
    for name, table in data.items():
        base = table.get("variant_of") if isinstance(table, dict) else None
        if base is not None and base not in bases:
            Place(origin[name], name).fail_here("variant_of", f"{base!r} is not allowed; allowed: {', '.join(bases)} "
                                                "(a task that is not itself a variant)")
        tables[name] = {**data[base], **table} if base is not None else table  # a variant: the base's fields, changed
    return {name: _task(Place(origin[name], name), name, table) for name, table in tables.items()}


# ---------------------------------------------------------------------------------------------- methods
@dataclass(frozen=True)
class Method:
    name: str = field(metadata=rule(read=False))
    learner: str  # one of LEARNERS, or a plug-in "package.module:Factory" (suites.definition.plugins)
    label: str = ""  # default: the name
    guide: str = field(default="none", metadata=rule(choices=GUIDES))
    threshold: float = field(default=0.8, metadata=rule(minimum=0.0))
    estimator: str = field(default="mle", metadata=rule(key="knowledge.estimator", choices=ESTIMATORS))
    thresholds: str = field(default="niw", metadata=rule(key="knowledge.thresholds", choices=THRESHOLD_SOURCES))
    params: dict = field(default_factory=dict)
    eval_episodes: int = field(default=100, metadata=rule(minimum=1))
    pretrain_episodes: int = field(default=0, metadata=rule(minimum=0))
    description: str = ""
    plugin: dict = field(default_factory=dict, metadata=rule(read=False))  # a plug-in's needs_knowledge, needs_demos

    @property
    def is_plugin(self) -> bool:
        return plugins.is_plugin(self.learner)

    @property
    def needs_knowledge(self) -> bool:
        return self.guide != "none" or self.learner == "knowledge" or self.plugin.get("needs_knowledge", False)

    @property
    def needs_demos(self) -> bool:
        return self.needs_knowledge or self.learner in ("dqfd", "bc") or self.plugin.get("needs_demos", False)

    @property
    def trains(self) -> bool:
        return self.learner in TRAINING_LEARNERS or self.is_plugin

    @property
    def batches_seeds(self) -> bool:
        """Whether a block may hold several seeds (a plug-in trains one seed per trial)."""
        return not self.is_plugin

    @property
    def batches_own_demos(self) -> bool:
        """Whether seeds that each draw their own demonstrations (``demos = "per_seed"``) may share a
        block: a PPO learner's guide (``rlbnk.knowledge.SeedKnowledge``), BC and the knowledge module
        alone keep one module or policy per seed; DQfD's replay holds one demonstration set per block."""
        return self.batches_seeds and self.learner in ("ppo", "ppo_finetune", "bc", "knowledge")


def config_class(learner: str):
    """The config dataclass of a learner (rlbnk_baselines.configs: no torch, no learner code)."""
    module, name = LEARNER_CONFIGS[learner].split(":")
    return getattr(importlib.import_module(module), name)


def check_params(place: Place, params: Any, learner: str = "ppo") -> dict:
    """Hyperparameters must be fields of the learner's config, of their annotated type, in range; a
    plug-in's are passed through as given (read_fields has checked they form a table)."""
    if plugins.is_plugin(learner):
        return dict(params)
    if LEARNER_CONFIGS.get(learner) is None:
        if params:
            place.fail(place.where, f"the {learner} learner takes no params")
        return {}
    cls = config_class(learner)
    values = read_fields(cls, place, params, only_present=True)
    try:
        cls(**values)
    except (ValueError, TypeError) as exc:
        place.fail(place.where, str(exc))
    return values


def _method(place: Place, name: str, table: Any, known_plugins: dict) -> Method:
    values = read_fields(Method, place, table, given={"name": name})
    learner = values["learner"]
    if plugins.is_plugin(learner):
        try:  # read_definitions has imported the user's plug-ins once; another file's are imported here
            values["plugin"] = known_plugins.get(learner) or plugins.plugin_info(learner)
        except plugins.PluginError as exc:
            place.fail_here("learner", str(exc))
    elif learner not in LEARNERS:
        place.fail_here("learner", f"{learner!r} is not allowed; allowed: {', '.join(LEARNERS)}, "
                        "or a plug-in 'package.module:Factory'")
    values["label"] = values.get("label") or name
    values["params"] = check_params(place.at("params"), values.get("params", {}), values["learner"])
    method = Method(**values)
    if method.learner != "ppo" and method.guide != "none":
        place.fail_here("guide", "only the ppo learner takes a guide")
    if (method.learner == "ppo_finetune") != (method.pretrain_episodes > 0):
        place.fail_here("pretrain_episodes", "a positive count is needed by, and only by, ppo_finetune")
    return method


def load_methods(path: Path = CONFIG_DIR / "methods.toml", definitions: dict | None = None) -> dict[str, Method]:
    """The methods of ``path``; those of the package's ``methods.toml`` with the user's methods merged
    in (of ``definitions``, else of the innermost :func:`extended`)."""
    data = read_file(path)
    user = _definitions(definitions) if Path(path) == CONFIG_DIR / "methods.toml" else {}
    origin = _merged(data, path, user.get("methods"))
    known = user.get("plugins") or {}
    return {name: _method(Place(origin[name], name), name, table, known) for name, table in data.items()}


def load_hyperparams(learner: str = "ppo") -> dict[str, dict]:
    """Per-task overrides of a learner's config defaults (rl-zoo style): config/hyperparams/<learner>.toml."""
    family = "ppo" if learner == "ppo_finetune" else learner
    path = CONFIG_DIR / "hyperparams" / f"{family}.toml"
    if LEARNER_CONFIGS.get(family) is None or not path.exists():
        return {}
    data = read_file(path)
    return {task: check_params(Place(path, task), table, family) for task, table in data.items()}


# ---------------------------------------------------------------------------------------------- suites
def noise_setting_name(setting: str, phi: float) -> str:
    """The setting name of a noise setting's evaluation rows at one noise level."""
    return f"{setting}_phi{phi:.2f}"


def noise_names(setting: dict) -> list[str]:
    """The evaluation-row settings of a (manifest) setting's noise levels, in Phi order."""
    return [noise_setting_name(setting["name"], phi) for phi in setting.get("noise", [])]


@dataclass(frozen=True)
class Setting:
    """One experimental condition: a task, the MDP the agent learns in, and how it is measured.

    ``physics`` is the MDP the agent learns and is evaluated in; ``source_physics`` is where the
    demonstrations (and PPO-finetune's pre-training) come from: equal except in generalization.
    """

    name: str
    task: str
    episodes: int = field(metadata=rule(minimum=1, maximum=MAX_EPISODES))
    methods: tuple[str, ...] = field(metadata=rule(read=False))  # the setting's own list or the suite's
    physics: dict = field(default_factory=dict, metadata=rule(read=False))
    source_physics: dict = field(default_factory=dict, metadata=rule(read=False))
    figure: str = ""
    sparse_T: int | None = field(default=None, metadata=rule(key="reward.sparse_T", minimum=1))  # sum of the
    # last T rewards every T steps
    sparse_flush: bool = field(default=False, metadata=rule(key="reward.flush"))  # deliver the partial window
    # at episode end (not the paper's wording)
    noise: tuple[float, ...] = field(default=(), metadata=rule(key="noise.phi"))  # Phi values: trained without
    # noise, evaluated with o = s + zeta
    noise_rollouts: int = field(default=500, metadata=rule(key="noise.rollouts", minimum=1))
    # The demonstrations (the paper is silent on the expert; sensitivity varies these). None: the task's.
    expert: str | None = None  # suites.experts kind: "ppo", "ppo250", "controller", ...
    expert_epsilon: float = field(default=0.0, metadata=rule(minimum=0.0))  # the demonstrator acts at random
    # with this probability (the random action is what is recorded)
    demo_pairs: int | None = field(default=None, metadata=rule(minimum=1))
    demo_protocol: str | None = field(default=None, metadata=rule(choices=DEMO_PROTOCOLS))  # None: the task's (resolved)
    demos: str = field(default="shared", metadata=rule(choices=DEMO_MODES))  # per_seed: each seed draws its own
    # demonstrations, so its own NIW thresholds and knowledge module (one seed per block)
    switch_threshold: float | None = field(default=None, metadata=rule(minimum=0.0))  # Lambda of every switch method
    knowledge_thresholds: str | None = field(default=None, metadata=rule(choices=THRESHOLD_SOURCES))  # of every
    # knowledge-using method: "niw" or the paper's tables
    obs_norm: str = field(default="none", metadata=rule(choices=OBS_NORMS))
    claims_as: str = ""  # the paper's setting whose claims this one tests (CartPole-v0, normalised inputs)
    factors: dict = field(default_factory=dict, metadata=rule(read=False))  # the `cross` values that made it
    suite: str = field(default="", metadata=rule(read=False))  # the suite file that defined it (`all` differs)

    def noise_setting(self, phi: float) -> str:
        """The setting name of the evaluation rows at one noise level."""
        return noise_setting_name(self.name, phi)

    def method_here(self, method: "Method") -> "Method":
        """The method as this setting runs it: its Lambda and threshold source, where the setting sets them."""
        changes = {}
        if self.switch_threshold is not None and method.guide == "switch":
            changes["threshold"] = self.switch_threshold
        if self.knowledge_thresholds is not None and method.needs_knowledge:
            changes["thresholds"] = self.knowledge_thresholds
        return dataclasses.replace(method, **changes) if changes else method


@dataclass(frozen=True)
class Suite:
    name: str = field(metadata=rule(read=False))
    path: Path = field(metadata=rule(read=False))
    description: str = ""
    seeds: int = field(default=5, metadata=rule(minimum=1, maximum=MAX_SEEDS))
    settings: tuple[Setting, ...] = field(default=(), metadata=rule(read=False))
    smoke_seeds: int = field(default=1, metadata=rule(key="smoke.seeds", minimum=1, maximum=MAX_SEEDS))
    smoke_episodes: int = field(default=20, metadata=rule(key="smoke.episodes", minimum=1, maximum=MAX_EPISODES))
    smoke_params: dict = field(default_factory=dict, metadata=rule(key="smoke.params"))
    smoke_noise_rollouts: int = field(default=20, metadata=rule(key="smoke.noise_rollouts", minimum=1))
    definitions: dict = field(default_factory=dict, metadata=rule(read=False))  # a suite file's own tasks and
    # methods (read_definitions); {} for a built-in suite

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
        if not self.definitions:  # a built-in suite's manifest stays as it was
            del out["definitions"]
        return out


SETTING_EXTRA = ("methods", "physics", "source_physics", "cross")  # read by _setting itself
SUITE_EXTRA = ("methods", "settings", "include")


def list_suites() -> list[str]:
    return sorted(p.stem for p in DEFS_DIR.glob("*.toml"))


def _physics(place: Place, table: Any, task: Task) -> dict:
    if task.env != "cartpole" and table:  # the PLE games have no physics to set: say so, not "allowed: " and nothing
        env = "" if task.env == task.name else f" (a {task.env} task)"
        place.fail(place.where, f"task {task.name!r}{env} has no physics to set; physics applies to cartpole "
                                f"tasks ({', '.join(PHYSICS_FIELDS)})")
    table = table_of(place, table, PHYSICS_FIELDS)
    values = {k: check_value(place, k, v, float, minimum=1e-6) for k, v in table.items()}
    for k, v in values.items():
        if not math.isfinite(v):
            place.fail_here(k, f"must be a positive finite number, got {v!r}")
    return {**task.physics, **values}


def _method_list(place: Place, key: str, names: Any, methods: dict) -> tuple[str, ...]:
    if not isinstance(names, list) or not names:
        place.fail_here(key, "must be a non-empty list of method names")
    for i, m in enumerate(names):
        if m not in methods:
            place.fail_here(f"{key}[{i}]", f"unknown method {m!r}; allowed: {', '.join(methods)}")
    if len(set(names)) != len(names):
        place.fail_here(key, "lists a method twice")
    return tuple(names)


def _setting(place: Place, table: Any, suite_methods: tuple | None, tasks: dict, methods: dict,
             suite_name: str) -> Setting:
    values = read_fields(Setting, place, table, extra=SETTING_EXTRA,
                         given={"methods": (), "suite": suite_name})
    if values["task"] not in tasks:
        place.fail_here("task", f"{values['task']!r} is not allowed; allowed: {', '.join(tasks)}")
    task = tasks[values["task"]]
    values["physics"] = _physics(place.at("physics"), table.get("physics", {}), task)
    source = _physics(place.at("source_physics"), table.get("source_physics", {}), task)
    values["source_physics"] = source if "source_physics" in table else values["physics"]
    if "methods" in table:
        values["methods"] = _method_list(place, "methods", table["methods"], methods)
    elif suite_methods:
        values["methods"] = suite_methods
    else:
        place.fail_here("methods", "required (the suite lists no default methods)")
    for j, phi in enumerate(values["noise"]):
        if phi < 0:
            place.fail_here(f"noise.phi[{j}]", f"must be a number >= 0, got {phi!r}")
    if values["noise"] and task.env != "cartpole":
        place.fail_here("noise", "the batched noise evaluation supports the cartpole task only")
    if values["expert"] is not None:
        from suites.experts import available

        if values["expert"] not in available(task.env):
            place.fail_here("expert", f"{values['expert']!r} is not allowed; allowed: {', '.join(available(task.env))}")
    values["demo_protocol"] = values["demo_protocol"] or task.demo_protocol  # the manifest records the one used
    if not values["expert_epsilon"] < 1.0:
        place.fail_here("expert_epsilon", f"must be in [0, 1), got {values['expert_epsilon']!r}")
    if values["obs_norm"] == "ranges" and task.obs_low is None:
        place.fail_here("obs_norm", f"task {task.name!r} gives no obs_low/obs_high in tasks.toml")
    return Setting(**values)


def _crossed(place: Place, table: Any) -> list[tuple[Place, dict, dict]]:
    """A setting table with a ``cross`` sub-table -> one table per combination of the listed values
    (named ``<name>-<short><value>...``, in the order given), each with its ``factors``."""
    if not isinstance(table, dict) or "cross" not in table:
        return [(place, table, {})]
    cross = table_of(place.at("cross"), table["cross"], tuple(CROSS_FIELDS))
    if not cross:
        place.fail_here("cross", "must list at least one field")
    for key, vals in cross.items():
        if not isinstance(vals, list) or not vals:
            place.at("cross").fail_here(key, "must be a non-empty list of values")
        if key in table:
            place.at("cross").fail_here(key, "is also set in the setting itself; set it in one place")
    out = []
    for combo in itertools.product(*cross.values()):
        factors = dict(zip(cross, combo))
        suffix = "".join(f"-{CROSS_FIELDS[k]}{v}" for k, v in factors.items())
        body = {k: v for k, v in table.items() if k != "cross"}
        body.update(factors, name=f"{table.get('name', '')}{suffix}")
        out.append((place, body, factors))
    return out


def is_suite_path(text: str) -> bool:
    """A command-line suite that names a file (``run PATH``) rather than a built-in suite."""
    return "/" in text or text.endswith(".toml")


def suite_named(text: str) -> Suite:
    """A built-in suite by name, or a suite file by path with the tasks and methods of its folder."""
    if not is_suite_path(text):
        return load_suite(text)
    path = Path(text)
    if not path.is_file():
        raise DefinitionError(f"{path}: suite file not found (a suite argument containing '/' or ending in .toml is a "
                              f"path; built-in suites: {', '.join(list_suites())})")
    if path.stem in USER_FILES:
        raise DefinitionError(f"{path}: holds the folder's {path.stem}, not a suite; name the suite file otherwise")
    return load_suite(path.stem, path, read_definitions(path))


def _included(place: Place, key: str, other: Any, path: Path, definitions: dict | None,
              within: tuple) -> tuple[Setting, ...]:
    """The settings of an included suite: a built-in name, or (from a suite file) a sibling file
    ``<name>.toml`` of the same folder, which shares its tasks and methods."""
    if definitions and isinstance(other, str) and other.endswith(".toml") and "/" not in other:
        sibling = path.parent / other
        if not sibling.is_file() or Path(other).stem in USER_FILES:
            place.fail_here(key, f"no suite file {other!r} next to {path.name}")
        if sibling.resolve() in within:
            place.fail_here(key, f"{other!r} includes itself (through {', '.join(p.name for p in within)})")
        return load_suite(sibling.stem, sibling, definitions, within).settings
    builtin = [n for n in list_suites() if (DEFS_DIR / f"{n}.toml").resolve() != Path(path).resolve()]  # not itself
    if other not in builtin:
        place.fail_here(key, f"unknown suite {other!r}; allowed: " + ", ".join(builtin)
                        + (", or a suite file of this folder (<name>.toml)" if definitions else ""))
    return load_suite(other).settings


def load_suite(name: str, path: Path | None = None, definitions: dict | None = None, _within: tuple = ()) -> Suite:
    """Load and validate a suite; unknown names list the suites that exist.

    A suite either lists its own ``settings`` or ``include``s other suites (``all``), whose
    settings keep their own methods and budgets. ``definitions``: the user's tasks and methods
    (:func:`read_definitions`), which the suite and everything run from it see.
    """
    if path is None:
        if name not in list_suites():
            raise DefinitionError(f"unknown suite {name!r}; available: {', '.join(list_suites())}")
        path = DEFS_DIR / f"{name}.toml"
    with extended(definitions):
        return _suite(path, definitions, _within + (Path(path).resolve(),))


def _suite(path: Path, definitions: dict | None, within: tuple) -> Suite:
    data = read_file(path)
    place = Place(path)
    tasks, methods = load_tasks(), load_methods()
    values = read_fields(Suite, place, data, extra=SUITE_EXTRA,
                         given={"name": path.stem, "path": path, "definitions": definitions or {}})
    values["smoke_params"] = check_params(place.at("smoke.params"), values.get("smoke_params", {}))
    suite_methods = _method_list(place, "methods", data["methods"], methods) if "methods" in data else None
    settings: list[Setting] = []
    if "include" in data:
        if "settings" in data:
            place.fail_here("include", "a suite has either settings or include, not both")
        others = check_value(place, "include", data["include"], list)
        for j, other in enumerate(others):
            settings.extend(_included(place, f"include[{j}]", other, path, definitions, within))
    else:
        if "settings" not in data:
            place.fail_here("settings", "required field is missing")
        raw = check_value(place, "settings", data["settings"], list)
        if not raw:
            place.fail_here("settings", "at least one setting is needed")
        settings = [dataclasses.replace(_setting(spot, t, suite_methods, tasks, methods, path.stem), factors=factors)
                    for i, entry in enumerate(raw) for spot, t, factors in _crossed(place.at(f"settings[{i}]"), entry)]
    names = [s.name for s in settings] + [s.noise_setting(p) for s in settings for p in s.noise]
    if len(set(names)) != len(names):
        place.fail_here("settings", f"setting names must be unique, got {names}")
    return Suite(**{**values, "settings": tuple(settings)})
