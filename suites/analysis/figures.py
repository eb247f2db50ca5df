"""The report's figures: learning curves per setting (Figures 7-9) and return vs noise (Figure 10).

Every band or bar is a 95% percentile-bootstrap confidence interval of the mean over seeds (the unit
of observation, as in :mod:`suites.analysis.stats` and rliable), drawn with a fixed random state.
matplotlib draws off-screen (Agg) and the files carry no timestamps, so the same records give the
same PNG and PDF bytes. Each method has one colour and line style, keyed by its name, in every figure.
The probability-of-improvement panel is :mod:`suites.analysis.improvement`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from suites.analysis import metrics, stats  # noqa: E402
from suites.definition.registry import noise_names  # noqa: E402
from suites.store.phases import is_checkpoint  # noqa: E402

SMOOTH = 10  # episodes in the moving average drawn in the figures
CONFIDENCE = 0.95
N_BOOT = 2000
BOOT_SEED = 0  # one random state for every band: a band depends on its own curves only


class Style(NamedTuple):
    color: str
    ls: str | tuple


# Okabe-Ito and Paul Tol colour-blind-safe colours, one per shipped method. Any two differ by
# CIEDE2000 >= 20 for normal vision; pairs that come close under protan/deutan simulation differ in
# line style (tests/test_figures.py checks both). Learners are solid, their variants dashed, fixed
# policies (flat lines) dashed, dash-dotted or dotted.
STYLES = {
    "ppo": Style("#0072B2", "-"),
    "rlbnk_switch": Style("#D55E00", "-"),
    "rlbnk_concat": Style("#009E73", "-"),
    "rlbnk_switch_table2": Style("#CC79A7", "-"),
    "dqfd": Style("#56B4E9", "-"),
    "ppo_finetune": Style("#882255", "-"),
    "rlbnk_switch_authors": Style("#E69F00", "--"),
    "ppo_faithful": Style("#332288", "--"),
    # BC clones the expert, so their flat lines often coincide: BC's dash-dot falls in the expert's gaps
    "expert": Style("#000000", (0, (5, 5))),
    "bc": Style("#999933", (5, (2.5, 1, 1, 5.5))),
    "knowledge": Style("#888888", ":"),
}
# For a method not in the table: colours and dash patterns none of the table uses, so an unknown
# method never looks like a shipped one.
FALLBACK_COLORS = ["#44AA99", "#CC6677", "#AA4499", "#117733", "#661100", "#6699CC", "#DDAA33"]
FALLBACK_LINESTYLES = [(0, (6, 1.5)), (0, (4, 1.5, 1, 1.5, 1, 1.5)), (0, (1.5, 1)), (0, (8, 2, 2, 2))]


def method_style(name: str) -> Style:
    """The method's colour and line style: from :data:`STYLES`, else from a hash of its name (sha256,
    not Python's salted ``hash``) so it is the same in every run."""
    if name in STYLES:
        return STYLES[name]
    h = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "big")
    return Style(FALLBACK_COLORS[h % len(FALLBACK_COLORS)],
                 FALLBACK_LINESTYLES[h // len(FALLBACK_COLORS) % len(FALLBACK_LINESTYLES)])


def method_colors(names, methods: dict | None = None) -> dict[str, Style]:
    """The :class:`Style` of each method in ``names``. Keyed by the name alone (``methods`` is not
    consulted), so a method looks the same whichever methods share the figure."""
    return {n: method_style(n) for n in names}


def label(methods: dict, name: str) -> str:
    return methods[name].label if name in methods else name


class Entry(NamedTuple):
    """What a panel drew for one method, for the figure's legend."""
    handle: object
    detail: str            # e.g. "n=5": once in the legend when every panel agrees, else per panel
    ends_at: int | None    # last episode of a curve shorter than the panel's longest one


def mean_ci(stack: np.ndarray, confidence: float = CONFIDENCE, n_boot: int = N_BOOT,
            seed: int = BOOT_SEED) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap CI of the mean over seeds at every point: ``stack`` ``(n_seeds, n_points)``
    -> ``(low, high)``, each ``(n_points,)``.

    As rliable does, a resample draws whole seeds (the same seeds at every point) with the indices of
    :func:`suites.analysis.stats.bootstrap_ci` (``default_rng(seed).integers``), so each point's
    interval is that function's on the point's column. A resampled mean lies within the seeds'
    range, so the band never leaves it (a capped return keeps its cap).
    """
    stack = np.asarray(stack, dtype=float)
    n = stack.shape[0]
    idx = np.random.default_rng(seed).integers(0, n, size=(n_boot, n))
    counts = (idx[:, :, None] == np.arange(n)).sum(axis=1)  # (n_boot, n): times each seed is drawn
    boot = counts @ stack / n  # all resampled means without an (n_boot, n, n_points) array
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(boot, [tail, 100 - tail], axis=0)
    return low, high


def split_evals(evals: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(fixed-policy rows, learners' greedy checkpoint rows) of a panel's ``phase == "eval"`` rows
    (the rule: :func:`suites.store.phases.is_checkpoint`)."""
    checkpoint = is_checkpoint(evals)
    return evals[~checkpoint], evals[checkpoint]


def draw_learning_curves(ax, train: pd.DataFrame, evals: pd.DataFrame, styles: dict, title: str) -> dict[str, Entry]:
    """Mean over seeds of each method's moving-average return with its 95% bootstrap CI; flat lines
    for fixed policies; learners' greedy checkpoints (if recorded) as hollow markers."""
    entries: dict[str, Entry] = {}
    stacks = {}
    for method, g in train.groupby("method", sort=False):
        curves = [metrics.moving_average(run.sort_values("episode")["true_return"].to_numpy(), SMOOTH)
                  for _, run in g.groupby("seed")]
        length = min(len(c) for c in curves)  # align on the episodes every seed has
        stacks[method] = np.stack([c[:length] for c in curves])
    longest = max((s.shape[1] for s in stacks.values()), default=0)
    for method, stack in stacks.items():
        style = styles[method]
        x = np.arange(1, stack.shape[1] + 1)
        low, high = mean_ci(stack)
        (line,) = ax.plot(x, stack.mean(axis=0), color=style.color, ls=style.ls, lw=1.5, zorder=3)
        ax.fill_between(x, low, high, color=style.color, alpha=0.18, lw=0)
        ends_at = int(x[-1]) if x[-1] < longest else None
        if ends_at:  # mark where it stops, so it is not read as a flat line
            ax.plot(x[-1], line.get_ydata()[-1], marker="|", ms=10, mew=2, color=style.color, zorder=4)
        entries[method] = Entry(line, f"n={len(stack)}", ends_at)
    fixed, checkpoints = split_evals(evals)
    # a learner's own evaluation rows are checkpoints of its curve, never a flat line
    fixed = fixed[~fixed["method"].isin(stacks)]
    for method, g in fixed.groupby("method", sort=False):
        style = styles[method]
        line = ax.axhline(g["true_return"].mean(), color=style.color, ls=style.ls, lw=1.3)
        entries[method] = Entry(line, f"mean of {len(g)} evaluation episodes", None)
    checkpoints = checkpoints[checkpoints["method"].isin(stacks)]
    for method, g in checkpoints.groupby("method", sort=False):
        # per seed first, so a seed with more evaluation episodes does not weigh more
        per_seed = g.groupby(["after_episode", "seed"])["true_return"].mean().groupby("after_episode").mean()
        ax.plot(per_seed.index, per_seed.to_numpy(), ls="none", marker="o", ms=4, mfc="white", mew=1.2,
                color=styles[method].color, zorder=5)
    if len(checkpoints):
        entries["__checkpoints__"] = Entry(
            Line2D([], [], ls="none", marker="o", ms=4, mfc="white", mew=1.2, color="0.35"),
            "greedy evaluation at checkpoints, mean over seeds", None)
    ax.set_xlabel("Episode")
    ax.set_ylabel(f"Return ({SMOOTH}-episode moving average)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    return entries


def draw_noise(ax, evals: pd.DataFrame, setting: dict, styles: dict) -> dict[str, Entry]:
    """Figure 10: return vs Phi; each seed's rollouts are averaged, then mean over seeds with a 95%
    bootstrap CI.

    The paper's Figure 10 draws mean +- std over rollouts; that std pools the spread of rollouts
    within one policy with the spread between seeds, runs past the 500 cap and says nothing about
    whether two methods differ. Seeds are the independent runs, so the bars are the uncertainty of
    the method's mean, as in the learning curves; the report's noise table keeps the paper's mean +-
    std over rollouts. Noise settings hold only the trained policies' rollouts, so every row counts.
    """
    phis = np.asarray(setting["noise"], dtype=float)
    sub = evals[evals["setting"].isin(noise_names(setting))]
    groups = list(sub.groupby("method", sort=False))
    step = 0.15 * (min(np.diff(phis)) if len(phis) > 1 else 0.1) / max(len(groups), 1)
    entries: dict[str, Entry] = {}
    for i, (method, g) in enumerate(groups):
        per_seed = g.groupby(["noise_phi", "seed"])["true_return"].mean()  # the records' Phi column
        mean = np.full(len(phis), np.nan)
        bounds = np.full((2, len(phis)), np.nan)
        for j, phi in enumerate(phis):
            if phi in per_seed.index.get_level_values(0):
                values = per_seed.loc[phi].to_numpy()
                mean[j] = values.mean()
                bounds[:, j] = stats.bootstrap_ci(values, n_boot=N_BOOT, confidence=CONFIDENCE, seed=BOOT_SEED)
        style = styles[method]
        dodge = (i - (len(groups) - 1) / 2) * step  # side by side, so overlapping bars stay readable
        bars = ax.errorbar(phis + dodge, mean, yerr=np.abs(bounds - mean), color=style.color, ls=style.ls,
                           marker="o", capsize=3, lw=1.5)
        seeds = g["seed"].nunique()
        entries[method] = Entry(bars, f"{seeds} seeds x {len(g) // max(seeds * len(phis), 1)} rollouts", None)
    ax.set_xlabel("Disturbance strength Phi (max |zeta_i|)")
    ax.set_ylabel("Return per rollout (mean over seeds)")
    ax.set_title(f"{setting['name']}: {setting.get('figure') or 'noise'} analogue", fontsize=10)
    ax.grid(alpha=0.3)
    return entries


def legend_label(name: str, drawn: list[tuple[str, Entry]]) -> str:
    """One legend text for a method over the panels ``drawn`` ((panel, entry) pairs) of a figure."""
    details = {entry.detail for _, entry in drawn}
    if len(details) == 1:
        parts = list(details)
    else:  # seed counts differ by panel (an adaptive run extends only some arms): say each panel's
        parts = [", ".join(f"{entry.detail} in {panel}" for panel, entry in drawn)]
    ends = {panel: entry.ends_at for panel, entry in drawn if entry.ends_at}
    if ends and len(ends) == len(drawn) and len(set(ends.values())) == 1:
        parts.append(f"ends at episode {next(iter(ends.values()))}")
    elif ends:
        parts.append("ends at episode " + ", ".join(f"{e} in {panel}" for panel, e in ends.items()))
    return f"{name} ({', '.join(parts)})" if parts else name


def shared_legend(fig, handles: dict, ncol: int) -> int:
    """The figure's legend below its panels, in as many of ``ncol`` columns as fit its width (long
    per-panel labels take fewer); returns its number of rows."""
    renderer = fig.canvas.get_renderer()
    while True:
        legend = fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=ncol,
                            fontsize=8, frameon=False, handlelength=3.5)  # long enough to show each dash pattern
        if ncol == 1 or legend.get_window_extent(renderer).width <= fig.bbox.width:
            return -(-len(handles) // ncol)
        legend.remove()
        ncol -= 1


def in_registry_order(names, methods: dict) -> list[str]:
    """``names`` in ``suites/config/methods.toml`` order; names it lacks after them, as given."""
    rank = {name: i for i, name in enumerate(methods)}
    names = list(names)
    return sorted(names, key=lambda n: (rank.get(n, len(rank)), names.index(n)))


def save_figure(fig, out: Path, stem: str) -> None:
    """PNG and PDF, without timestamps, so the same records give the same files."""
    fig.savefig(out / f"{stem}.png", metadata={"Software": None})
    fig.savefig(out / f"{stem}.pdf", metadata={"Creator": None, "Producer": None, "CreationDate": None})
    plt.close(fig)


def group_figure(group: str, settings: list[dict], records: pd.DataFrame, methods: dict, styles: dict,
                 out: Path) -> str:
    """One figure per suite of origin, one panel per setting (Figure 7, 8 or 9), or Figure 10."""
    noise = [s for s in settings if s.get("noise")]
    styles = {**method_colors(records["method"].unique()), **styles}  # a method the caller did not list
    panels = [("noise", s) for s in noise] + [("curves", s) for s in settings if not s.get("noise")]
    fig, axes = plt.subplots(1, len(panels), figsize=(max(5.4 * len(panels), 8.0), 5.0), dpi=110, squeeze=False)
    drawn: dict[str, list[tuple[str, Entry]]] = {}
    for ax, (kind, setting) in zip(axes[0], panels):
        sub = records[records["setting"].isin(noise_names(setting) if kind == "noise" else [setting["name"]])]
        if kind == "noise":
            entries = draw_noise(ax, sub[sub["phase"] == "eval"], setting, styles)
        else:
            title = f"{setting['name']}: {setting.get('figure') or 'learning curves'}"
            entries = draw_learning_curves(ax, sub[sub["phase"] == "train"], sub[sub["phase"] == "eval"], styles,
                                           title)
        for method, entry in entries.items():
            drawn.setdefault(method, []).append((setting["name"], entry))
    handles = {}
    for method in in_registry_order(drawn, methods):  # the same order in every figure
        pairs = drawn[method]
        if method == "__checkpoints__":
            handles[pairs[0][1].detail] = pairs[0][1].handle
        else:
            handles[legend_label(label(methods, method), pairs)] = pairs[0][1].handle
    rows = shared_legend(fig, handles, min(3 if len(panels) > 1 else 2, len(handles)))
    what = "bars" if len(noise) == len(panels) else "shaded" if not noise else "shading and bars"
    fig.suptitle(f"{group}: mean over seeds; {what}: 95% bootstrap CI of the mean (seeds resampled)", fontsize=10)
    fig.tight_layout(rect=(0, 0.045 * rows + 0.02, 1, 0.97))
    stem = f"fig_{group}"
    save_figure(fig, out, stem)
    return f"{stem}.png"
