"""The report's figures: learning curves per setting (Figures 7-9) and return vs noise (Figure 10).

matplotlib draws off-screen (Agg) and the files carry no timestamps, so the same records give the
same PNG and PDF bytes.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from suites.analysis import metrics  # noqa: E402
from suites.definition.registry import noise_names  # noqa: E402

SMOOTH = 10  # episodes in the moving average drawn in the figures
PALETTE = ["#0173b2", "#de8f05", "#029e73", "#d55e00", "#cc78bc", "#ca9161", "#949494", "#56b4e9"]  # colorblind


def label(methods: dict, name: str) -> str:
    return methods[name].label if name in methods else name


FIXED_STYLES = [("#000000", "--"), ("#7b3294", "-."), ("#666666", ":")]  # expert, imitation, knowledge...


def method_colors(names, methods: dict) -> dict[str, str]:
    """One colour per method, the same in every panel of a run's figures; learners take the
    colour-blind palette in order, fixed policies dark colours (drawn with their own dash styles)."""
    learners = [n for n in names if n not in methods or methods[n].trains]
    fixed = [n for n in names if n not in learners]
    colors = {n: PALETTE[i % len(PALETTE)] for i, n in enumerate(learners)}
    colors.update({n: FIXED_STYLES[i % len(FIXED_STYLES)][0] for i, n in enumerate(fixed)})
    return colors


def _dash(color: str) -> str:
    return next((style for c, style in FIXED_STYLES if c == color), "--")


def draw_learning_curves(ax, train: pd.DataFrame, evals: pd.DataFrame, methods: dict, colors: dict,
                         title: str) -> None:
    """Mean over seeds of each method's moving-average return, with a +-1 std band; flat lines for fixed policies."""
    for method, g in train.groupby("method", sort=False):
        curves = [metrics.moving_average(run.sort_values("episode")["true_return"].to_numpy(), SMOOTH)
                  for _, run in g.groupby("seed")]
        length = min(len(c) for c in curves)  # align on the episodes every seed has
        stack = np.stack([c[:length] for c in curves])
        mean, std = stack.mean(axis=0), stack.std(axis=0)
        x = np.arange(1, length + 1)
        ax.plot(x, mean, color=colors[method], lw=1.5, zorder=3,  # above the flat lines
                label=f"{label(methods, method)} (n={len(curves)})")
        ax.fill_between(x, mean - std, mean + std, color=colors[method], alpha=0.18, lw=0)
    for method, g in evals.groupby("method", sort=False):
        ax.axhline(g["true_return"].mean(), color=colors[method], ls=_dash(colors[method]), lw=1.3,
                   label=f"{label(methods, method)} (mean of {len(g)} episodes)")
    ax.set_xlabel("Episode")
    ax.set_ylabel(f"Return ({SMOOTH}-episode moving average)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)


def draw_noise(ax, evals: pd.DataFrame, setting: dict, methods: dict, colors: dict) -> None:
    """Figure 10: return vs Phi, mean +- std over all rollouts (of every seed) per method."""
    phis = setting["noise"]
    names = noise_names(setting)
    sub = evals[evals["setting"].isin(names)]
    groups = list(sub.groupby("method", sort=False))
    step = 0.15 * (min(np.diff(phis)) if len(phis) > 1 else 0.1) / max(len(groups), 1)
    for i, (method, g) in enumerate(groups):
        stats = g.groupby("setting")["true_return"].agg(["mean", "std"]).reindex(names)
        dodge = (i - (len(groups) - 1) / 2) * step  # side by side, so overlapping bars stay readable
        ax.errorbar(np.asarray(phis) + dodge, stats["mean"], yerr=stats["std"], color=colors[method], marker="o", capsize=3, lw=1.5,
                    label=f"{label(methods, method)} ({g['seed'].nunique()} seeds x "
                          f"{len(g) // max(g['seed'].nunique() * len(phis), 1)} rollouts)")
    ax.set_xlabel("Disturbance strength Phi (max |zeta_i|)")
    ax.set_ylabel("Return per rollout (mean ± std)")
    ax.set_title(f"{setting['name']}: {setting.get('figure') or 'noise'} analogue", fontsize=10)
    ax.grid(alpha=0.3)


def save_figure(fig, out: Path, stem: str) -> None:
    """PNG and PDF, without timestamps, so the same records give the same files."""
    fig.savefig(out / f"{stem}.png", metadata={"Software": None})
    fig.savefig(out / f"{stem}.pdf", metadata={"Creator": None, "Producer": None, "CreationDate": None})
    plt.close(fig)


def group_figure(group: str, settings: list[dict], records: pd.DataFrame, methods: dict, colors: dict,
                 out: Path) -> str:
    """One figure per suite of origin, one panel per setting (Figure 7, 8 or 9), or Figure 10."""
    noise = [s for s in settings if s.get("noise")]
    panels = [("noise", s) for s in noise] + [("curves", s) for s in settings if not s.get("noise")]
    fig, axes = plt.subplots(1, len(panels), figsize=(max(5.4 * len(panels), 8.0), 5.0), dpi=110, squeeze=False)
    for ax, (kind, setting) in zip(axes[0], panels):
        sub = records[records["setting"].isin(noise_names(setting) if kind == "noise" else [setting["name"]])]
        if kind == "noise":
            draw_noise(ax, sub[sub["phase"] == "eval"], setting, methods, colors)
        else:
            title = f"{setting['name']}: {setting.get('figure') or 'learning curves'}"
            draw_learning_curves(ax, sub[sub["phase"] == "train"], sub[sub["phase"] == "eval"], methods, colors,
                                 title)
    handles: dict[str, object] = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab.rsplit(" (", 1)[0] if len(panels) > 1 else lab, h)  # drop per-panel counts
    rows = -(-len(handles) // 3)
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=min(3, len(handles)),
               fontsize=8, frameon=False)
    fig.suptitle(f"{group}: mean ± std over seeds" if not noise else f"{group}: mean ± std over rollouts",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.045 * rows + 0.02, 1, 0.97))
    stem = f"fig_{group}"
    save_figure(fig, out, stem)
    return f"{stem}.png"
