"""The suite's own per-seed metrics for the validation: published per-seed tables, split by suite.

``results/published/<run>/report/per_seed.csv`` is the table the claims of a published run were
tested on (:func:`suites.analysis.per_seed.per_seed_table`, one row per setting x method x seed); the
package carries that of each paper suite's main published run (``suites/measured/per_seed/<run>.csv``,
written by ``suites docs``). The null
simulation of :mod:`.simulate` resamples it suite by suite (normal, sparse_reward, ...), so each
suite's metrics stand alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from suites.locations import MEASURED_PER_SEED

if TYPE_CHECKING:  # annotations only: pandas is imported where frames are made
    import pandas as pd

SUITES = ("normal", "sparse_reward", "generalization", "noise")


class PerSeedError(ValueError):
    """A per-seed table that cannot be read; one line."""


def _by_suite(table: pd.DataFrame, source: str) -> dict[str, pd.DataFrame]:
    from suites.definition.registry import load_suite, noise_setting_name

    out, claimed = {}, set()
    for name in SUITES:
        settings = set()
        for s in load_suite(name).settings:
            settings.add(s.name)
            settings.update(noise_setting_name(s.name, phi) for phi in s.noise)
        claimed |= settings
        part = table[table["setting"].isin(settings)]
        if not part.empty:
            out[f"{name} ({source})"] = part.reset_index(drop=True)
    rest = table[~table["setting"].isin(claimed)]
    if not rest.empty:
        out[f"other settings ({source})"] = rest.reset_index(drop=True)
    return out


def read_tables(paths: list[Path]) -> dict[str, pd.DataFrame]:
    """``{"<suite> (<run>)": per-seed rows}`` of each CSV in ``paths``."""
    import pandas as pd  # here: the command line imports this module for PerSeedError alone

    out = {}
    for path in paths:
        try:
            table = pd.read_csv(path)
        except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
            raise PerSeedError(f"{path}: cannot be read as a per-seed table ({exc})") from None
        missing = [c for c in ("setting", "method", "seed") if c not in table.columns]
        if missing:
            raise PerSeedError(f"{path}: not a per-seed table (no column {', '.join(missing)})")
        path = Path(path)  # a run's report/per_seed.csv, or the package's per_seed/<run>.csv
        out.update(_by_suite(table, path.parent.name if path.name == "per_seed.csv" else path.stem))
    return out


def published_tables() -> dict[str, pd.DataFrame]:
    return read_tables(sorted(MEASURED_PER_SEED.glob("*.csv")))
