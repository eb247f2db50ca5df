"""What an environment kind declares: the one door through which a task's environment comes in.

A task of ``tasks.toml`` names its environment kind, ``env = "<name>"``: a built-in one is the module
``suites.envs.<name>`` (CartPole, the PLE games), a user's one a dotted module path
(``env = "mypkg.corridor"``, found like a learner plug-in: the suite file's folder is on ``sys.path``).
Either module defines ``ENV = EnvKind(...)``; :func:`env_kind` imports it and returns that object.
Nothing else in the code names an environment: it asks the env kind.
"""

from __future__ import annotations

import functools
import importlib
import pkgutil
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

__all__ = ["EnvKind", "UnknownEnvError", "env_kind", "builtin_envs", "resolve"]


def _default_frame_rate(physics: dict) -> float:
    return 30.0


@dataclass(frozen=True)
class EnvKind:
    """An environment kind, as the rest of the suite asks about it.

    - ``make(task, physics)``: the gymnasium environment of a task (``physics``: the task's merged with
      the setting's; it truncates itself at ``task.max_episode_steps``).
    - ``physics``: the physics a task or setting may set, name -> (default, unit); {} for none.
    - ``vector``: ``"package.module:function"``, ``function(task, n, physics)`` a numpy-vectorised form of
      ``n`` copies (resolved on use: it builds on the env's module), or None (a list of ``make``'s).
    - ``return_cap_is_step_limit``: it pays at most 1 a step, so a return's ceiling is the step limit
      (``Task.max_return``; a variant with another limit rescales the claims' margins).
    - ``noise``: the batched observation-noise evaluation (``noise`` in a setting) supports it.
    - ``controllers``: expert name -> ``"package.module:function"``, a policy obs -> action, resolved on use
      (the experts import the envs, never the other way).
    - ``ppo_expert``: ``python -m suites expert train <task>`` can train a PPO expert of its tasks.
    - ``frame_rate(physics)``: frames per second of real-time playback (``python -m suites watch``).
    """

    make: Callable[[Any, dict], Any]
    physics: Mapping[str, tuple[float, str]] = field(default_factory=dict)
    vector: str | None = None
    return_cap_is_step_limit: bool = False
    noise: bool = False
    controllers: Mapping[str, str] = field(default_factory=dict)
    ppo_expert: bool = False
    frame_rate: Callable[[dict], float] = _default_frame_rate


class UnknownEnvError(ValueError):
    """``env`` names no environment kind; the message is one line naming the ones there are (the
    registry turns it into a :class:`suites.definition.schema.DefinitionError` naming the file and field;
    suites/envs stays below suites/definition in the import graph)."""


def module_of(name: str) -> str:
    """The module of an env name: ``suites.envs.<name>`` for a built-in one, else the dotted path itself."""
    return name if "." in name else f"{__package__}.{name}"


@functools.cache
def builtin_envs() -> tuple[str, ...]:
    """The built-in env kinds: the modules of the ``suites.envs`` package that define ``ENV``."""
    package = importlib.import_module(__package__)
    found = []
    for info in pkgutil.iter_modules(package.__path__):
        if info.ispkg or info.name.startswith("_") or info.name == "kind":
            continue
        if isinstance(getattr(importlib.import_module(f"{__package__}.{info.name}"), "ENV", None), EnvKind):
            found.append(info.name)
    return tuple(sorted(found))


def _unknown(name: Any, why: str) -> UnknownEnvError:
    return UnknownEnvError(f"{name!r} is not allowed ({why}); allowed: {', '.join(builtin_envs())}, "
                           "or a module 'package.module' of your own that defines ENV = EnvKind(...)")


@functools.cache
def _kind(name: str) -> EnvKind:
    module_name = module_of(name)
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and (module_name == exc.name or module_name.startswith(exc.name + ".")):
            raise _unknown(name, f"no module {module_name}") from None
        raise
    kind = getattr(module, "ENV", None)
    if not isinstance(kind, EnvKind):
        raise _unknown(name, f"module {module_name} defines no ENV = EnvKind(...)")
    return kind


def env_kind(name: str) -> EnvKind:
    """The :class:`EnvKind` of env ``name`` (its module's ``ENV``), or an :class:`UnknownEnvError`."""
    if not isinstance(name, str) or not name or name.startswith(".") or name.endswith("."):
        raise _unknown(name, "an env is a name of suites/envs or a dotted module path")
    return _kind(name)


def resolve(ref: str) -> Any:
    """``"package.module:attribute"`` -> that attribute (a controller declared by an env kind)."""
    module, _, attribute = ref.partition(":")
    return getattr(importlib.import_module(module), attribute)
