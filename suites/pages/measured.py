"""The package's copy of what the published runs measured (``suites/measured/``), so an installed
copy has it: every block's timing (the dry-run's rates) and, for each paper suite, the per-seed
table its main published run's claims were tested on (``validate-stats --data stored``).

Written by ``suites docs`` from ``results/published/`` beside the pages, and checked with them.
"""

from __future__ import annotations

import json
from pathlib import Path

from suites.analysis.claims.suite_data import SUITES


def main_runs(published: Path) -> dict[str, Path]:
    """Per paper suite, its main published run with a per-seed table (the results page's order: an
    adaptive run first, a whole one before a --partial one, more seeds first)."""
    from suites.pages.results import published_runs

    out: dict[str, Path] = {}
    for folder in published_runs(published) if published.is_dir() else []:
        name = json.loads((folder / "manifest.json").read_text())["suite"]["name"]
        covers = SUITES if name == "all" else (name,) if name in SUITES else ()
        if (folder / "report" / "per_seed.csv").exists():
            for suite in covers:
                out.setdefault(suite, folder)
    return out


def measured_files(published: Path) -> dict[str, str]:
    """{path under suites/measured/: text}."""
    from suites.execution.estimate.rates import published_timings

    files = {}
    timings = published_timings(published) if published.is_dir() else None
    if timings is not None and not timings.empty:
        files["timings.csv"] = timings.to_csv(index=False, float_format="%.6g")
    for folder in dict.fromkeys(main_runs(published).values()):
        files[f"per_seed/{folder.name}.csv"] = (folder / "report" / "per_seed.csv").read_text()
    return files
