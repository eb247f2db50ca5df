"""Tasks (``suites/config/tasks.toml``): an environment kind (:mod:`suites.envs`), the paper's
features, NIW grids and thresholds, the expert and how its demonstrations are collected."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from suites.definition import plugins
from suites.definition.schema import Place, read_fields, read_file, rule
from suites.definition.user_files import active, merged
from suites.locations import CONFIG_DIR

DEMO_PROTOCOLS = ("greedy", "sampled", "short", "training")  # how the demonstrations are collected
# (suites.execution.demos): the expert greedy; sampling its policy (a controller's is deterministic);
# greedy in episodes of SHORT_EPISODE steps; the last pairs of the suite's PPO while it trains on the task
# A task's `env` is an env kind: a module of suites/envs or the user's dotted module path, defining ENV
# (suites.envs.kind; its physics, its vectorised form, its experts...): see env_kind.


@dataclass(frozen=True)
class Task:
    name: str = field(metadata=rule(read=False))
    env: str  # an env kind: a module of suites/envs ("cartpole") or a user's "package.module" (suites.envs.kind)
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
    paper_table: str = ""  # the paper's table of this task's thresholds and NIW ("Table 2"), for the pages

    @property
    def kind(self):
        """The task's env kind (:class:`suites.envs.kind.EnvKind`)."""
        return env_kind(self.env)

    @property
    def max_return(self) -> float | None:
        """The largest return an episode can have: an env kind that pays 1 a step (CartPole) reaches
        its step limit; the others (the PLE games) have no fixed ceiling (None)."""
        return float(self.max_episode_steps) if self.kind.return_cap_is_step_limit else None

    def physical_rank(self, actions):
        """Action indices -> their rank in the physical order (the NIW distance needs that order)."""
        import numpy as np

        if self.action_order is None:
            return np.asarray(actions)
        rank = np.empty(self.n_actions, dtype=np.int64)
        rank[list(self.action_order)] = np.arange(self.n_actions)
        return rank[np.asarray(actions)]


def env_kind(env: str):
    """The env kind a task's ``env`` names (:func:`suites.envs.kind.env_kind`)."""
    from suites.envs.kind import env_kind as find  # imported on use: the envs' modules import gymnasium

    return find(env)


def envs_with(flag) -> str:
    """The built-in env kinds for which ``flag(kind)`` holds, for an error message."""
    from suites.envs.kind import builtin_envs

    return ", ".join(name for name in builtin_envs() if flag(env_kind(name)))


def _task(place: Place, name: str, table: Any) -> Task:
    values = read_fields(Task, place, table, given={"name": name})
    from suites.envs.kind import UnknownEnvError

    try:
        env_kind(values["env"])
    except UnknownEnvError as exc:
        place.fail_here("env", str(exc))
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
    user = active(definitions) if package else {}
    plugins.add_to_path(user.get("folder"))  # a user's env kind ("package.module") lies in the suite's folder
    origin = merged(data, path, user.get("tasks"))
    bases = [n for n, t in data.items() if not (isinstance(t, dict) and "variant_of" in t)]
    tables = {}
    for name, table in data.items():
        base = table.get("variant_of") if isinstance(table, dict) else None
        if base is not None and base not in bases:
            Place(origin[name], name).fail_here("variant_of", f"{base!r} is not allowed; allowed: {', '.join(bases)} "
                                                "(a task that is not itself a variant)")
        tables[name] = {**data[base], **table} if base is not None else table  # a variant: the base's fields, changed
    return {name: _task(Place(origin[name], name), name, table) for name, table in tables.items()}
