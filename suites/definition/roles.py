"""``suites/config/roles.toml``: which built-in setting or task plays which role where the code needs
one by name (the paper's Figure 7 setting, the README's headline rows, the calibration's tasks), so
that no Python file names a task."""

from __future__ import annotations

import functools

from suites.definition.schema import Place, read_file
from suites.locations import CONFIG_DIR

ROLES_PATH = CONFIG_DIR / "roles.toml"


@functools.cache
def roles() -> dict:
    data = read_file(ROLES_PATH)
    place = Place(ROLES_PATH)
    if not isinstance(data.get("figure7_setting"), str):
        place.fail_here("figure7_setting", "must be a setting name")
    for i, row in enumerate(data.get("headline") or []):
        if not (isinstance(row, dict) and all(isinstance(row.get(k), str) for k in ("setting", "metric", "label"))):
            place.fail_here(f"headline[{i}]", "must be a table of setting, metric and label (strings)")
    calibration = data.get("calibration")
    if not (isinstance(calibration, dict) and isinstance(calibration.get("task"), str)
            and isinstance(calibration.get("expert"), str) and isinstance(calibration.get("eval_tasks"), list)):
        place.fail_here("calibration", "must be a table of task, expert (strings) and eval_tasks (a list)")
    return data


def figure7_setting() -> str:
    """The setting (and task) of the paper's Figure 7(a) claims."""
    return roles()["figure7_setting"]


def headline_rows() -> tuple[tuple[str, str, str], ...]:
    """The README's results rows: (setting, metric, row label)."""
    return tuple((r["setting"], r["metric"], r["label"]) for r in roles().get("headline") or [])


def calibration() -> dict:
    """``task``, ``expert`` and ``eval_tasks`` of ``python -m suites calibrate``."""
    return roles()["calibration"]
