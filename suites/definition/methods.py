"""Methods (``suites/config/methods.toml``): a learner (a module of :mod:`suites.learners`, or a
plug-in), an optional RLBNK guide, and the options that differ from its config's defaults; a
learner's per-task overrides in ``suites/config/hyperparams/<learner>.toml``."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from suites import learners
from suites.definition import plugins
from suites.definition.schema import Place, read_fields, read_file, rule
from suites.definition.user_files import active, merged
from suites.locations import CONFIG_DIR

GUIDES = ("none", "switch", "concat")
ESTIMATORS = ("mle", "bdeu")
THRESHOLD_SOURCES = ("niw", "paper")
@dataclass(frozen=True)
class Method:
    name: str = field(metadata=rule(read=False))
    learner: str  # a module of suites.learners, or a plug-in "package.module:Factory" (suites.definition.plugins)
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
    def kind(self) -> learners.Learner | None:
        """The built-in learner (None for a plug-in)."""
        return None if self.is_plugin else learners.get(self.learner)

    @property
    def needs_knowledge(self) -> bool:
        if self.is_plugin:
            return self.plugin.get("needs_knowledge", False)
        return self.guide != "none" or self.kind.needs_knowledge

    @property
    def needs_demos(self) -> bool:
        if self.is_plugin:
            return self.needs_knowledge or self.plugin.get("needs_demos", False)
        return self.needs_knowledge or self.kind.needs_demos

    @property
    def trains(self) -> bool:
        return self.is_plugin or self.kind.trains

    @property
    def batches_seeds(self) -> bool:
        """Whether a block may hold several seeds (a plug-in trains one seed per trial)."""
        return not self.is_plugin

    @property
    def batches_own_demos(self) -> bool:
        """Whether seeds that each draw their own demonstrations (``demos = "per_seed"``) may share a
        block: a PPO learner's guide (``rlbnk.knowledge.SeedKnowledge``), BC and the knowledge module
        alone keep one module or policy per seed; DQfD's replay holds one demonstration set per block."""
        return self.batches_seeds and self.kind.per_seed_demos


def config_class(learner: str):
    """The config dataclass of a built-in learner (rlbnk_baselines.configs: no torch, no learner code)."""
    return learners.get(learner).config_class()


def check_params(place: Place, params: Any, learner: str = "ppo") -> dict:
    """Hyperparameters must be fields of the learner's config, of their annotated type, in range; a
    plug-in's are passed through as given (read_fields has checked they form a table)."""
    if plugins.is_plugin(learner):
        return dict(params)
    if learners.get(learner).config is None:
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
    elif learner not in learners.names():
        place.fail_here("learner", f"{learner!r} is not allowed; allowed: {', '.join(learners.names())}, "
                        "or a plug-in 'package.module:Factory'")
    values["label"] = values.get("label") or name
    values["params"] = check_params(place.at("params"), values.get("params", {}), values["learner"])
    method = Method(**values)
    kind = method.kind
    if method.guide != "none" and not (kind is not None and kind.takes_guide):
        takes = [n for n in learners.names() if learners.get(n).takes_guide]
        place.fail_here("guide", f"only the {', '.join(takes)} learner takes a guide")
    if (kind is not None and kind.pretrains) != (method.pretrain_episodes > 0):
        needs = [n for n in learners.names() if learners.get(n).pretrains]
        place.fail_here("pretrain_episodes", f"a positive count is needed by, and only by, {', '.join(needs)}")
    return method


def load_methods(path: Path = CONFIG_DIR / "methods.toml", definitions: dict | None = None) -> dict[str, Method]:
    """The methods of ``path``; those of the package's ``methods.toml`` with the user's methods merged
    in (of ``definitions``, else of the innermost :func:`extended`)."""
    data = read_file(path)
    user = active(definitions) if Path(path) == CONFIG_DIR / "methods.toml" else {}
    origin = merged(data, path, user.get("methods"))
    known = user.get("plugins") or {}
    return {name: _method(Place(origin[name], name), name, table, known) for name, table in data.items()}


def load_hyperparams(learner: str = "ppo") -> dict[str, dict]:
    """Per-task overrides of a learner's config defaults (rl-zoo style): config/hyperparams/<learner>.toml."""
    if plugins.is_plugin(learner):
        return {}
    family = learners.get(learner).hyperparams
    path = CONFIG_DIR / "hyperparams" / f"{family}.toml"
    if family is None or not path.exists():
        return {}
    data = read_file(path)
    return {task: check_params(Place(path, task), table, learner) for task, table in data.items()}
