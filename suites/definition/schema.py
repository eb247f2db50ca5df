"""The one validator of the suite's TOML files.

A TOML table is read into a dataclass whose fields say what is allowed: the type comes from the
field's annotation (an integer is accepted where a number is asked, a boolean never), the TOML key
is the field's name unless :func:`rule` gives another (``"knowledge.estimator"`` reads a key of a
sub-table), and :func:`rule` adds the choices and the minimum. A field without a default is
required. Every mistake is one line naming the file, the field and what is allowed::

    tasks.toml: field 'cartpole.n_actions': must be >= 2, got 1
    claims.toml: claim 'fig7-x': field 'metric': 'speed' is not allowed; allowed: jump_start, ...
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from dataclasses import MISSING, dataclass
from pathlib import Path
from typing import Any, NoReturn


class DefinitionError(Exception):
    """A definition file that cannot be used; the message is one line for the user."""


def rule(*, key: str | None = None, choices: tuple | None = None, minimum: float | None = None,
         maximum: float | None = None, read: bool = True, default: Any = MISSING) -> dict:
    """Field metadata: ``key`` the TOML key (dotted for a sub-table's), ``choices``/``minimum``/``maximum``
    what is allowed, ``read=False`` for a field the loader fills in itself (a table's name, derived values),
    ``default`` the value when the file leaves the key out, for a field the dataclass itself requires."""
    return {"schema": {"key": key, "choices": choices, "minimum": minimum, "maximum": maximum, "read": read,
                       "default": default}}


_KIND_NAMES = {int: "an integer", float: "a number", str: "a string", bool: "true/false", list: "a list",
               dict: "a table", tuple: "a list"}


@dataclass(frozen=True)
class Place:
    """Where a table sits (file, dotted path), and how its errors read."""

    path: Path
    where: str = ""  # "settings[0]", "cartpole"; "" at the top of the file
    prefix: str = ""  # before "field ...": "claim 'x': "
    error: type = DefinitionError

    def name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def at(self, key: str) -> "Place":
        return dataclasses.replace(self, where=self.name(key))

    def fail(self, field: str, problem: str) -> NoReturn:
        """``field`` is the full dotted name (see :meth:`name`)."""
        raise self.error(" ".join(f"{self.path}: {self.prefix}field '{field}': {problem}".split()))

    def fail_here(self, key: str, problem: str) -> NoReturn:
        self.fail(self.name(key), problem)


def read_file(path: Path, error: type = DefinitionError) -> dict:
    if not path.exists():
        raise error(f"{path}: file not found")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))  # TOML is UTF-8, whatever the locale
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason}); TOML files are UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(" ".join(f"{path}: not valid TOML ({exc})".split())) from None


def table_of(place: Place, value: Any, allowed: tuple[str, ...]) -> dict:
    """``value`` must be a table whose keys are among ``allowed``."""
    if not isinstance(value, dict):
        place.fail(place.where or "(top level)", f"must be a table, got {value!r}")
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        place.fail_here(unknown[0], f"unknown field; allowed: {', '.join(allowed)}")
    return value


def _kind(annotation) -> tuple[type, type | None]:
    """(what TOML must give, the element type of a tuple) for a field annotation; None if unreadable."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        return _kind(args[0]) if len(args) == 1 else (object, None)
    if origin is tuple or annotation is tuple:
        args = [a for a in typing.get_args(annotation) if a is not Ellipsis]
        return tuple, (args[0] if len(args) == 1 and args[0] in _KIND_NAMES else None)
    if origin is not None:
        return origin, None
    return annotation, None


def check_value(place: Place, key: str, value: Any, kind: type, choices: tuple | None = None,
                minimum: float | None = None, element: type | None = None, maximum: float | None = None) -> Any:
    """``value`` (found at ``key`` of ``place``) as ``kind``, or a one-line error."""
    name = place.name(key)
    is_number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is float and is_number:
        value = float(value)
    elif kind is tuple and isinstance(value, list):
        for i, item in enumerate(value):
            if element is not None:
                check_value(place, f"{key}[{i}]", item, element)
        value = tuple(float(v) if element is float else v for v in value)
    elif kind is not object and not (isinstance(value, kind) and (kind is bool or not isinstance(value, bool))):
        place.fail(name, f"must be {_KIND_NAMES.get(kind, kind.__name__)}, got {value!r}")
    if choices is not None and value not in choices:
        place.fail(name, f"{value!r} is not allowed; allowed: {', '.join(map(str, choices))}")
    if minimum is not None and value < minimum:
        place.fail(name, f"must be >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        place.fail(name, f"must be <= {maximum:,}, got {value!r}")
    return value


def _toml_key(f: dataclasses.Field) -> str | None:
    spec = f.metadata.get("schema", {})
    if spec.get("read") is False:
        return None
    return spec.get("key") or f.name


def keys_of(cls) -> tuple[str, ...]:
    """The top-level TOML keys a dataclass reads (for "allowed: ..." messages and extra keys)."""
    seen: dict[str, None] = {}
    for f in dataclasses.fields(cls):
        key = _toml_key(f)
        if key:
            seen[key.split(".")[0]] = None
    return tuple(seen)


def read_fields(cls, place: Place, table: Any, extra: tuple[str, ...] = (), given: dict | None = None,
                only_present: bool = False) -> dict:
    """The keyword arguments of dataclass ``cls`` read from a TOML ``table``, defaults filled in.

    ``given``: values the loader decided itself (a table's name; fields it parses with checks of its
    own); ``extra``: keys the table may hold that the loader reads itself (a suite's ``include``);
    ``only_present``: just the values of the keys the table has (a config's overrides).
    """
    given = given or {}
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if _toml_key(f)]
    table = table_of(place, table, keys_of(cls) + tuple(extra))
    groups = {_toml_key(f).split(".")[0] for f in fields if "." in _toml_key(f)}
    subtables = {}
    for group in groups:
        inner = tuple(_toml_key(f).split(".", 1)[1] for f in fields if _toml_key(f).startswith(group + "."))
        subtables[group] = table_of(place.at(group), table.get(group, {}), inner)
    out = dict(given)
    for f in fields:
        if f.name in given:
            continue
        key = _toml_key(f)
        group, _, inner = key.rpartition(".")
        source, spot, k = (subtables[group], place.at(group), inner) if group else (table, place, key)
        spec = f.metadata.get("schema", {})
        if k not in source:
            if only_present:
                continue
            if spec.get("default", MISSING) is not MISSING:
                out[f.name] = spec["default"]
            elif f.default is not MISSING:
                out[f.name] = f.default
            elif f.default_factory is not MISSING:
                out[f.name] = f.default_factory()
            else:
                spot.fail_here(k, "required field is missing")
            continue
        kind, element = _kind(hints[f.name])
        out[f.name] = check_value(spot, k, source[k], kind, spec.get("choices"), spec.get("minimum"), element,
                                  spec.get("maximum"))
    return out
