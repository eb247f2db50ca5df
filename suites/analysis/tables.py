"""Markdown tables, built in one place: every table of the report, the leaderboard and the README.

Cells are text; a ``|`` inside one is escaped and a line break folded, so a claim's sentence or a
method's label cannot break the table (:mod:`suites.analysis.html` reads the escape back).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import pandas as pd


def cell(value) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence, rows: Iterable[Sequence], separator_cells: int | None = None) -> str:
    """A pipe table: the header, a ``|---|`` separator (``separator_cells`` wide, default the header's),
    then one line per row; no trailing newline."""
    width = len(header) if separator_cells is None else separator_cells
    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * width]
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def frame_table(frame: pd.DataFrame, digits: int = 1) -> str:
    """A DataFrame, its index as the first column, floats to ``digits`` decimals."""
    header = [frame.index.name or ""] + [str(c) for c in frame.columns]
    rows = [[idx] + [f"{v:.{digits}f}" if isinstance(v, float) else str(v) for v in row.tolist()]
            for idx, row in frame.iterrows()]
    return markdown_table(header, rows)
