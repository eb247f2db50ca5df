"""A forest plot of the claims' verdicts: each claim's main test (:attr:`ClaimResult.main`) as its
estimate with its 95% CI, coloured by the claim's verdict.

Estimates in different units never share an axis: there is one panel, with its own x scale, per
(figure, center) of the main tests, in the order the groups first appear. On each row dashed
segments mark the boundaries the verdict's tests are against (``ElementResult.bounds``); a thin grey
line across the panel marks "no effect" (``ElementResult.null_value``: 0 for a difference, 0.5 for
a probability of improvement, 1 for a ratio). matplotlib draws off-screen (Agg), nothing is random
and :func:`suites.analysis.figures.save_figure` writes no timestamps, so the same results give the
same PNG bytes.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from suites.analysis.claims.results import ClaimResult  # noqa: E402
from suites.analysis.figures import save_figure  # noqa: E402

# Okabe-Ito colours, one per verdict; a verdict not listed is drawn in black.
VERDICT_COLORS = {
    "reproduced": "#009E73",       # bluish green
    "not reproduced": "#D55E00",   # vermillion
    "tied at the cap": "#0072B2",  # blue
    "inconclusive": "#999999",     # grey
}
OTHER_COLOR = "#000000"
# an undecided claim that no test could decide at the seeds run (``ClaimResult.seeds_reason``: its
# family's smallest decisive size, or the cap floor's) is drawn hollow, apart from one that could and
# whose estimate lies too near its boundary
TOO_FEW = "inconclusive: too few seeds to decide (its family, or the cap)"
WITHIN = "inconclusive: could decide, undecided"


def style_of(r: ClaimResult) -> str:
    """The legend entry a result is drawn as."""
    if r.verdict != "inconclusive":
        return r.verdict
    return TOO_FEW if r.seeds_reason in ("family", "cap floor") else WITHIN
CENTER_LABELS = {
    "mean": "Δ mean",
    "median": "median − level",
    "slope": "slope per step",
    "slope difference": "Δ slope per step",
    "sd ratio": "SD ratio (method / baseline)",
    "poi": "P(method better)",
}
TITLE = "Claim verdicts: estimate of each claim's deciding test, with its 95% CI"
MAX_LABEL = 45
WIDTH = 8.0           # inches
ROW_HEIGHT = 0.28     # inches per claim row
PANEL_HEADER = 0.85   # inches per panel: title, ticks and x label
FIGURE_HEADER = 0.95  # inches: suptitle and legend
FOOTNOTE = 0.25       # inches, when there is one
PAD = 0.06            # of the panel's span, each side of the x range


def _drawable(r: ClaimResult) -> bool:
    return r.verdict != "not run" and r.main is not None


def panels(results: list[ClaimResult]) -> list[tuple[tuple[str, str], list[ClaimResult]]]:
    """The forest's panels: ((figure, center), its results), in the order each group first appears.

    A result that was not run or has no test is left out, and so is one whose main test has no
    estimate (a nan ``difference``; :func:`without_estimate` counts those).
    """
    groups: dict[tuple[str, str], list[ClaimResult]] = {}
    for r in results:
        if not _drawable(r) or math.isnan(r.main.difference):
            continue
        groups.setdefault((r.claim.figure, r.main.center), []).append(r)
    return list(groups.items())


def without_estimate(results: list[ClaimResult]) -> int:
    """How many results have a main test but no estimate (a nan ``difference``)."""
    return sum(1 for r in results if _drawable(r) and math.isnan(r.main.difference))


def row_label(claim_id: str) -> str:
    return claim_id if len(claim_id) <= MAX_LABEL else claim_id[:MAX_LABEL - 1] + "…"


def panel_title(figure: str, center: str) -> str:
    figure = (figure or "").strip()
    if figure in ("", "-"):
        where = "No figure"
    elif figure.lower().startswith("fig"):
        where = figure
    else:
        where = f"Figure {figure}"
    return f"{where}: {center} ({CENTER_LABELS.get(center, center)})"


def _bounds(t) -> tuple[float, ...]:
    return tuple(float(b) for b in getattr(t, "bounds", ()) or ())


def _null(t) -> float:
    return float(getattr(t, "null_value", 0.0))


def x_limits(rows: list[ClaimResult]) -> tuple[float, float]:
    """A panel's x range: every point, finite CI end, bound and the no-effect value, padded; never
    of zero width."""
    values = []
    for r in rows:
        t = r.main
        values += [t.difference, *t.ci, *_bounds(t), _null(t)]
    values = [v for v in values if math.isfinite(v)]
    low, high = min(values), max(values)
    span = high - low
    if span <= 0:
        span = abs(low) if low != 0 else 1.0
        return low - PAD * 2 * span, high + PAD * 2 * span
    return low - PAD * span, high + PAD * span


def _draw_panel(ax, key: tuple[str, str], rows: list[ClaimResult]) -> None:
    n = len(rows)
    xlow, xhigh = x_limits(rows)
    nulls = list(dict.fromkeys(_null(r.main) for r in rows))
    for null in nulls:
        ax.axvline(null, color="0.55", lw=0.8, zorder=1)
    for i, r in enumerate(rows):
        t, y = r.main, n - 1 - i  # the first result on top
        color = VERDICT_COLORS.get(r.verdict, OTHER_COLOR)
        hollow = style_of(r) == TOO_FEW
        for b in _bounds(t):
            if math.isfinite(b):
                ax.plot([b, b], [y - 0.38, y + 0.38], color="0.2", ls=(0, (3, 2)), lw=1.0, zorder=2)
        low, high = t.ci
        if not (math.isnan(low) or math.isnan(high)):
            # an infinite end (a one-sided interval) runs to the panel's edge
            low = max(low, xlow) if math.isfinite(low) else xlow
            high = min(high, xhigh) if math.isfinite(high) else xhigh
            ax.plot([low, high], [y, y], color=color, lw=1.2 if hollow else 2.2, ls=(0, (2, 1.5)) if hollow else "-",
                    solid_capstyle="butt", zorder=3)
        if hollow:
            ax.plot(t.difference, y, "o", color=color, mfc="white", mec=color, mew=1.3, ms=6, zorder=4)
        else:
            ax.plot(t.difference, y, "o", color=color, mec="white", mew=0.6, ms=6, zorder=4)
    ax.set_xlim(xlow, xhigh)
    ax.set_ylim(-0.6, n - 0.4)
    ax.set_yticks(range(n - 1, -1, -1), [row_label(r.claim.id) for r in rows])
    ax.tick_params(axis="y", labelsize=8, length=0)
    ax.tick_params(axis="x", labelsize=8)
    ax.set_title(panel_title(*key), fontsize=9, loc="left")
    ax.set_xlabel(CENTER_LABELS.get(key[1], key[1]), fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    for y in range(n - 1):  # faint separators, so a row's bound is read on its own row
        ax.axhline(y + 0.5, color="0.92", lw=0.6, zorder=0)


def _legend(fig, results: list[ClaimResult]) -> None:
    counts: dict[str, int] = {}
    for _, rows in panels(results):
        for r in rows:
            counts[style_of(r)] = counts.get(style_of(r), 0) + 1
    styles = [v for v in VERDICT_COLORS if v != "inconclusive"] + [WITHIN, TOO_FEW]
    order = [v for v in styles if v in counts] + sorted(v for v in counts if v not in styles)

    def handle(v: str) -> Line2D:
        color = VERDICT_COLORS.get("inconclusive" if v in (WITHIN, TOO_FEW) else v, OTHER_COLOR)
        if v == TOO_FEW:
            return Line2D([], [], color=color, lw=1.2, ls=(0, (2, 1.5)), marker="o", mfc="white", mec=color,
                          mew=1.3, ms=6)
        return Line2D([], [], color=color, lw=2.2, marker="o", mec="white", ms=6)

    handles = [handle(v) for v in order]
    labels = [f"{v} ({counts[v]})" for v in order]
    handles += [Line2D([], [], color="0.2", ls=(0, (3, 2)), lw=1.0), Line2D([], [], color="0.55", lw=0.8)]
    labels += ["bound of the test", "no effect"]
    # the figure's title is the legend's, so constrained layout keeps them apart; as many columns as fit
    renderer = fig.canvas.get_renderer()
    ncol = len(labels)
    while True:
        legend = fig.legend(handles, labels, loc="outside upper center", ncol=ncol, fontsize=8, frameon=False,
                            handlelength=2.5, columnspacing=1.5, title=TITLE, title_fontsize=10)
        if ncol <= 2 or legend.get_window_extent(renderer).width <= 0.98 * fig.bbox.width:
            return
        legend.remove()
        ncol = -(-len(labels) // 2) if ncol > -(-len(labels) // 2) else ncol - 1


def forest_figure(results: list[ClaimResult], out: Path, stem: str = "claims_forest") -> str | None:
    """Write ``stem``.png/.pdf in ``out``: the forest plot of ``results``; returns the PNG's name, or
    None (and writes nothing) when no result has an estimate to draw."""
    groups = panels(results)
    if not groups:
        return None
    missing = without_estimate(results)
    n_rows = sum(len(rows) for _, rows in groups)
    height = FIGURE_HEADER + PANEL_HEADER * len(groups) + ROW_HEIGHT * n_rows + (FOOTNOTE if missing else 0)
    ratios = [PANEL_HEADER + ROW_HEIGHT * len(rows) for _, rows in groups]
    fig = plt.figure(figsize=(WIDTH, height), dpi=110, layout="constrained")
    grid = fig.add_gridspec(len(groups), 1, height_ratios=ratios)
    for i, (key, rows) in enumerate(groups):
        _draw_panel(fig.add_subplot(grid[i, 0]), key, rows)
    _legend(fig, results)
    if missing:
        fig.supxlabel(f"{missing} claim{'s' if missing != 1 else ''} without an estimate (not drawn)",
                      fontsize=7, x=0.01, ha="left", color="0.3")
    save_figure(fig, out, stem)
    return f"{stem}.png"
