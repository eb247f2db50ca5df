"""Suites (``suites/defs/<suite>.toml``, or a suite file by path): settings x methods x seeds, with
budgets; a setting is one experimental condition (a task, its MDP, how it is measured)."""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from suites.definition import plugins
from suites.definition.methods import THRESHOLD_SOURCES, Method, check_params, load_methods
from suites.definition.schema import DefinitionError, Place, check_value, read_fields, read_file, rule, table_of
from suites.definition.tasks import DEMO_PROTOCOLS, Task, env_kind, envs_with, load_tasks
from suites.definition.user_files import USER_FILES, extended
from suites.locations import DEFS_DIR

# Limits of a plan, checked before it is built (building is linear in its trials):
MAX_SEEDS = 9_000  # a trial seed's environment seeds stay apart from every other seed's below it
# (the layout: suites.execution.trial's offsets)
MAX_EPISODES = 100_000  # per trial: a seed's records are held in memory until the seed finishes
MAX_TRIALS = 100_000  # settings x methods x seeds: the manifest keeps one entry per trial
DEMO_MODES = ("shared", "per_seed")  # one demonstration set for all seeds (the paper) or one per seed
OBS_NORMS = ("none", "ranges")  # network inputs: raw, or each coordinate mapped from the task's obs range to [-1, 1]
# setting fields a `cross` table may vary; the short names make the generated setting names
CROSS_FIELDS = {"expert": "expert", "expert_epsilon": "eps", "demo_pairs": "pairs", "demo_protocol": "protocol",
                "demos": "demos",
                "switch_threshold": "lambda", "knowledge_thresholds": "thresholds", "obs_norm": "obsnorm"}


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
    fields = tuple(task.kind.physics)
    if not fields and table:  # the PLE games have no physics to set: say so, not "allowed: " and nothing
        env = "" if task.env == task.name else f" (a {task.env} task)"
        having = envs_with(lambda kind: kind.physics)
        named = ", ".join(dict.fromkeys(f for n in having.split(", ") if n for f in env_kind(n).physics))
        place.fail(place.where, f"task {task.name!r}{env} has no physics to set; physics applies to {having} "
                                f"tasks ({named})")
    table = table_of(place, table, fields)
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
    if values["noise"] and not task.kind.noise:
        place.fail_here("noise", f"the batched noise evaluation supports the {envs_with(lambda kind: kind.noise)} "
                                 "task only")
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
