"""A suite file's own tasks and methods: ``tasks.toml`` and ``methods.toml`` beside it, merged over the
package's (a table named like a built-in overrides that one's fields, a new name adds one), and
:func:`extended`, inside which the loaders see them wherever the suite runs."""

from __future__ import annotations

import hashlib
import json
from contextlib import contextmanager
from pathlib import Path

from suites.definition import plugins

USER_FILES = ("tasks", "methods")  # <kind>.toml next to a suite file: the user's tasks and methods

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


def active(given: dict | None) -> dict:
    """``given``, else the innermost :func:`extended` definitions, else none."""
    return given if given is not None else (_ACTIVE[-1] if _ACTIVE else {})


def merged(data: dict, path: Path, user: dict | None) -> dict[str, Path]:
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
