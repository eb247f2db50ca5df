"""The sensitivity section of a report: where RLBNK's claims hold, over the protocol choices that the
suite's settings vary (their ``factors``, from a ``cross`` table): the demonstrator, the demonstration
budget, Lambda, the threshold source and one demonstration set per seed.

A *cell* is one combination of factor values. A method's arm in a cell is its seeds in a setting whose
values agree with the cell on the factors the method depends on (PPO on none, so one PPO arm is every
cell's baseline; BC and DQfD on the demonstrations; RLBNK-concat also on the thresholds; RLBNK-switch
on all). The Fig. 7 (CartPole) claims of ``suites/config/claims.toml`` are tested in every cell where
their arms exist, with the same evaluators, one Holm family per cell.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402

from suites.analysis import stats  # noqa: E402
from suites.analysis.claims import evaluate_claims  # noqa: E402
from suites.analysis.claims import condition_table  # noqa: E402
from suites.analysis.claims.conditions import demo_protocol_of  # noqa: E402
from suites.analysis.figures import mean_ci, method_style, save_figure  # noqa: E402

FACTORS = ("demonstrator", "demo_protocol", "demo_pairs", "demos", "thresholds", "switch_threshold")
DEMO_FACTORS = ("demonstrator", "demo_protocol", "demo_pairs", "demos")
HEATMAP_METRICS = (("jump_start", "jump-start (first 20 training episodes)"),
                   ("final_eval", "final greedy evaluation"))
METHOD, BASELINE = "rlbnk_switch", "ppo"


def has_factors(settings: list[dict]) -> bool:
    return any(s.get("factors") for s in settings)


def depends_on(method) -> tuple[str, ...]:
    """The factors a method's results can depend on (a condition's fields less the budget and the
    episode limit, which a sensitivity suite keeps fixed)."""
    return tuple(f for f in condition_table.depends_on(method) if f in FACTORS)


def resolve(setting: dict, method, task) -> dict:
    """The factor values a (setting, method) ran with, defaults filled in; None where it does not depend."""
    expert = setting.get("expert") or task.expert
    eps = setting.get("expert_epsilon") or 0.0
    values = {
        "demonstrator": expert + (f" eps{eps:g}" if eps else ""),
        "demo_protocol": demo_protocol_of(setting, task),
        "demo_pairs": int(setting.get("demo_pairs") or task.demo_pairs),
        "demos": setting.get("demos") or "shared",
        "thresholds": setting.get("knowledge_thresholds") or method.thresholds,
        "switch_threshold": float(setting["switch_threshold"]) if setting.get("switch_threshold") is not None
        else method.threshold,
    }
    used = depends_on(method)
    return {k: (v if k in used else None) for k, v in values.items()}


def factor_table(per_seed: pd.DataFrame, settings: list[dict], tasks: dict, methods: dict) -> pd.DataFrame:
    """``per_seed`` (one row per setting x method x seed) with one column per factor."""
    by_name = {s["name"]: s for s in settings if s.get("factors") is not None}
    rows = []
    for (name, method), group in per_seed.groupby(["setting", "method"], sort=False):
        if name not in by_name or method not in methods:
            continue
        setting = by_name[name]
        values = resolve(setting, methods[method], tasks[setting["task"]])
        rows.append(group.assign(**values))
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def _arm(table: pd.DataFrame, method: str, cell: dict) -> pd.DataFrame:
    sub = table[table["method"] == method]
    for k, v in cell.items():
        if v is not None and k in sub and sub[k].notna().any():
            sub = sub[sub[k] == v]
    return sub.drop_duplicates("seed")  # a cell two settings share (the defaults) counts once


def cells(table: pd.DataFrame, method: str | list[str] = METHOD, used: tuple[str, ...] = FACTORS) -> list[dict]:
    """Every combination of the ``used`` factors that ``method`` (or any of a list) ran with, in run order."""
    names = [method] if isinstance(method, str) else list(method)
    sub = table[table["method"].isin(names)][list(used)].drop_duplicates()
    return [dict(zip(used, row)) for row in sub.itertuples(index=False)]


def cell_name(cell: dict, defaults: dict) -> str:
    parts = [f"{cell['demonstrator']}, {cell['demo_pairs']} pairs"]
    if cell.get("demo_protocol") not in (None, defaults["demo_protocol"]):
        parts.append(f"{cell['demo_protocol']} demonstrations")
    if cell.get("demos") not in (None, "shared"):
        parts.append("demonstrations per seed")
    if cell.get("thresholds") not in (None, defaults["thresholds"]):
        parts.append(f"{'Table 2' if cell['thresholds'] == 'paper' else cell['thresholds']} thresholds")
    if cell.get("switch_threshold") not in (None, defaults["switch_threshold"]):
        parts.append(f"Lambda {cell['switch_threshold']:g}")
    return ", ".join(parts)


def difference(table: pd.DataFrame, cell: dict, metric: str, method: str = METHOD,
               baseline: str = BASELINE) -> tuple[float, float, int]:
    """(mean of method - mean of baseline, Welch two-sided p, seeds of the method) in a cell."""
    a = _arm(table, method, cell)[metric].dropna().to_numpy(float)
    b = _arm(table, baseline, cell)[metric].dropna().to_numpy(float)
    if len(a) < 2 or len(b) < 2:
        return np.nan, np.nan, len(a)
    d = float(a.mean() - b.mean())
    if np.std(a) == 0 and np.std(b) == 0:
        return d, (1.0 if d == 0 else 0.0), len(a)
    return d, float(stats.welch_t(a, b)[1]), len(a)


def heatmap_figure(table: pd.DataFrame, defaults: dict, out, stem: str = "fig_sensitivity_heatmaps") -> str | None:
    """Delta(switch - PPO) over demonstrator x demonstration budget at the other factors' defaults;
    '*' marks a difference significant after Holm over the panel's cells (Welch, two-sided, 0.05)."""
    grid = [c for c in cells(table) if c["demos"] == "shared" and c["thresholds"] == defaults["thresholds"]
            and c["demo_protocol"] == defaults["demo_protocol"]
            and c["switch_threshold"] == defaults["switch_threshold"]]
    experts = list(dict.fromkeys(c["demonstrator"] for c in grid))
    budgets = sorted({c["demo_pairs"] for c in grid})
    if len(experts) < 2 or len(budgets) < 2:
        return None
    fig, axes = plt.subplots(1, len(HEATMAP_METRICS), figsize=(6.2 * len(HEATMAP_METRICS), 0.55 * len(experts) + 2.6),
                             dpi=110, squeeze=False)
    for ax, (metric, title) in zip(axes[0], HEATMAP_METRICS):
        delta = np.full((len(experts), len(budgets)), np.nan)
        pvals = np.full_like(delta, np.nan)
        for c in grid:
            i, j = experts.index(c["demonstrator"]), budgets.index(c["demo_pairs"])
            delta[i, j], pvals[i, j], _ = difference(table, c, metric)
        ok = ~np.isnan(pvals)
        significant = np.zeros(ok.shape, dtype=bool)
        if ok.any():
            significant[ok] = stats.holm(pvals[ok])[0]
        span = np.nanmax(np.abs(delta)) if np.isfinite(delta).any() else 1.0
        norm = TwoSlopeNorm(vcenter=0.0, vmin=-max(span, 1e-9), vmax=max(span, 1e-9))
        image = ax.imshow(delta, cmap="RdBu", norm=norm, aspect="auto")
        for i in range(len(experts)):
            for j in range(len(budgets)):
                if np.isfinite(delta[i, j]):
                    dark = abs(delta[i, j]) > 0.6 * span
                    ax.text(j, i, f"{delta[i, j]:+.0f}" + ("*" if significant[i, j] else ""), ha="center",
                            va="center", fontsize=9, color="white" if dark else "black")
        ax.set_xticks(range(len(budgets)), [str(b) for b in budgets])
        ax.set_yticks(range(len(experts)), experts)
        ax.set_xlabel("demonstration pairs")
        ax.set_ylabel("demonstrator")
        ax.set_title(f"RLBNK-switch - PPO: {title}", fontsize=10)
        fig.colorbar(image, ax=ax, shrink=0.85, label="difference of means (return)")
    fig.suptitle("Sensitivity: blue = RLBNK-switch above PPO, red = below; * = significant (Welch, Holm over "
                 "the panel's cells, 0.05)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    save_figure(fig, out, stem)
    return f"{stem}.png"


def lambda_figure(table: pd.DataFrame, defaults: dict, out, stem: str = "fig_sensitivity_lambda") -> str | None:
    """Switch's jump-start and final greedy return against Lambda, per threshold source, with PPO's band."""
    lam = [c for c in cells(table) if c["demonstrator"] == defaults["demonstrator"] and c["demos"] == "shared"
           and c["demo_protocol"] == defaults["demo_protocol"]
           and c["demo_pairs"] == defaults["demo_pairs"]]
    if len({c["switch_threshold"] for c in lam}) < 2:
        return None
    fig, axes = plt.subplots(1, len(HEATMAP_METRICS), figsize=(11.5, 4.4), dpi=110, squeeze=False)
    ppo = table[table["method"] == BASELINE].drop_duplicates("seed")
    colors = {"niw": method_style(METHOD).color, "paper": method_style("rlbnk_switch_table2").color}
    for ax, (metric, title) in zip(axes[0], HEATMAP_METRICS):
        if len(ppo):
            values = ppo[metric].dropna().to_numpy(float)[None]
            low, high = mean_ci(values.T) if values.size > 1 else (values[0], values[0])
            ax.axhspan(float(np.min(low)), float(np.max(high)), color=method_style(BASELINE).color, alpha=0.15)
            ax.axhline(values.mean(), color=method_style(BASELINE).color, lw=1.5, label=f"PPO (n={values.size})")
        for source in sorted({c["thresholds"] for c in lam}):
            points = sorted((c for c in lam if c["thresholds"] == source), key=lambda c: c["switch_threshold"])
            xs, means, lows, highs = [], [], [], []
            for c in points:
                v = _arm(table, METHOD, c)[metric].dropna().to_numpy(float)
                if not len(v):
                    continue
                low, high = mean_ci(v[:, None])
                xs.append(c["switch_threshold"])
                means.append(v.mean())
                lows.append(low[0])
                highs.append(high[0])
            name = "Table 2" if source == "paper" else source.upper()
            ax.errorbar(xs, means, yerr=[np.subtract(means, lows), np.subtract(highs, means)], marker="o", capsize=3,
                        color=colors.get(source), label=f"RLBNK-switch, {name} thresholds")
        ax.axvline(defaults["switch_threshold"], color="0.6", ls=":", lw=1)
        ax.set_xlabel("switch threshold Lambda (the paper: 0.8)")
        ax.set_ylabel("return")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8, frameon=False)
    fig.suptitle(f"Lambda: {defaults['demonstrator']} demonstrator, {defaults['demo_pairs']} pairs; bars and band: "
                 "95% bootstrap CI of the mean over seeds", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    save_figure(fig, out, stem)
    return f"{stem}.png"


def claim_regions(table: pd.DataFrame, claims: list, methods: dict, defaults: dict,
                  base_setting: str | None = None) -> list[dict]:
    """Each claim about ``base_setting`` (default: the Figure 7 setting, suites/config/roles.toml) tested
    at its own alpha in every cell where its arms ran, a cell being a combination of the factors its
    methods depend on: one row per (claim, cell).
    No correction across cells: this maps where a claim holds; the verdicts are the claims section's."""
    if base_setting is None:
        from suites.definition.roles import figure7_setting

        base_setting = figure7_setting()
    rows = []
    present = set(table["method"])
    for claim in (c for c in claims if c.settings == (base_setting,)):
        names = {e.method for e in claim.elements()} | {e.baseline for e in claim.elements() if e.baseline}
        if not names <= present or not all(n in methods for n in names):
            continue
        used = tuple(f for f in FACTORS if any(f in depends_on(methods[n]) for n in names))
        if not used:
            continue
        for cell in cells(table, sorted(names), used):
            if any(v is None or v != v for v in cell.values()):
                continue
            frame = pd.concat([_arm(table, n, cell).assign(setting=base_setting) for n in sorted(names)],
                              ignore_index=True)
            result = evaluate_claims(frame, [claim], n_boot=0)[0]
            rows.append({"claim": claim.id, "text": claim.text, "cell": cell_name(cell, defaults),
                         "verdict": result.verdict, **cell})
    return rows


def findings(regions: list[dict]) -> str:
    """One line per claim: where it holds, where it fails, where it is undecided; the longest of the
    three is left unnamed, so each line stays short."""
    frame = pd.DataFrame(regions)
    if frame.empty or (frame["verdict"] == "not run").all():
        return "No CartPole claim of Figure 7 could be tested in these cells (each arm needs two seeds or more)."
    lines = []
    for claim, group in frame.groupby("claim", sort=False):
        group = group[group["verdict"] != "not run"]
        if group.empty:
            continue
        parts = {v: group[group["verdict"] == v]["cell"].tolist()
                 for v in ("reproduced", "not reproduced", "tied at the cap", "inconclusive")}
        parts = {v: c for v, c in parts.items() if c or v != "tied at the cap"}
        longest = max(parts, key=lambda v: len(parts[v]))
        words = {"reproduced": "holds", "not reproduced": "fails", "tied at the cap": "tied at the cap",
                 "inconclusive": "undecided"}
        said = [f"{words[v]} in {len(cells_)}" + ("" if v == longest or not cells_ else f" ({'; '.join(cells_)})")
                for v, cells_ in parts.items()]
        lines.append(f"- `{claim}`, {len(group)} cells: " + ", ".join(said) + ".")
    return "\n".join(lines)


def per_seed_demos_table(table: pd.DataFrame, defaults: dict) -> str | None:
    """RLBNK-switch - PPO with one shared demonstration set and with one per seed, at each budget."""
    at_defaults = [c for c in cells(table) if c["thresholds"] == defaults["thresholds"]
                   and c["demo_protocol"] == defaults["demo_protocol"]
                   and c["switch_threshold"] == defaults["switch_threshold"]]
    shared = {c["demo_pairs"]: c for c in at_defaults
              if c["demos"] == "shared" and c["demonstrator"] == defaults["demonstrator"]}
    own = {c["demo_pairs"]: c for c in at_defaults if c["demos"] == "per_seed"}
    budgets = sorted(set(shared) & set(own))
    if not budgets:
        return None
    lines = ["| pairs | demonstrations | jump-start diff (p) | final greedy diff (p) | switch final greedy (std) |",
             "|---|---|---|---|---|"]
    for n in budgets:
        for mode, c in (("shared", shared[n]), ("per seed", own[n])):
            js = difference(table, c, "jump_start")
            fe = difference(table, c, "final_eval")
            v = _arm(table, METHOD, c)["final_eval"].dropna()
            lines.append(f"| {n} | {mode} | {js[0]:+.1f} ({js[1]:.3f}) | {fe[0]:+.1f} ({fe[1]:.3f}) | "
                         f"{v.mean():.1f} ({v.std(ddof=1):.1f}) |")
    return "\n".join(lines)


def section(per_seed: pd.DataFrame, settings: list[dict], tasks: dict, methods: dict, claims: list, out) -> list[str]:
    """The report's markdown lines (and figures in ``out``) for a run whose settings have factors."""
    table = factor_table(per_seed, settings, tasks, methods)
    if table.empty or METHOD not in set(table["method"]):
        return []
    task = tasks[next(s["task"] for s in settings if s.get("factors") is not None)]
    # the defaults: the run's setting that varies nothing (its protocol as the run resolved it)
    base = next((s for s in settings if s.get("factors") == {}), {"demo_protocol": None})
    defaults = resolve(base, methods[METHOD], task)
    table.to_csv(out / "sensitivity.csv", index=False, float_format="%.6g")
    lines = ["## Sensitivity", "",
             f"Cells: combinations of the suite's factors; defaults: the {defaults['demonstrator']} demonstrator, "
             f"{defaults['demo_protocol']} protocol, {defaults['demo_pairs']} pairs, one demonstration set for all "
             "seeds, "
             f"{defaults['thresholds'].upper()} thresholds, Lambda {defaults['switch_threshold']:g}. PPO sees no "
             "demonstrations, so its one arm is every cell's baseline. Per-seed values with their factors: "
             "`sensitivity.csv`.", ""]
    heat = heatmap_figure(table, defaults, out)
    if heat:
        lines += [f"![heatmaps]({heat})", ""]
    lam = lambda_figure(table, defaults, out)
    if lam:
        lines += [f"![Lambda]({lam})", ""]
    demos = per_seed_demos_table(table, defaults)
    if demos:
        lines += ["One demonstration set for all seeds (the paper) or one per seed (each seed its own NIW thresholds "
                  "and knowledge module): RLBNK-switch - PPO, Welch two-sided p.", "", demos, ""]
    regions = claim_regions(table, claims, methods, defaults)
    if regions:
        pd.DataFrame(regions).to_csv(out / "sensitivity_claims.csv", index=False)
    lines += ["### Where the Figure 7 (CartPole) claims hold", "",
              "Each claim tested in each cell where its arms ran (a cell: a combination of the factors its "
              "methods depend on), with the claim's own test and margin at its own alpha, not corrected across "
              "cells: a map of where it holds, at this suite's budget (its settings' episodes, not the paper's "
              "1000). Per cell: `sensitivity_claims.csv`.", "", findings(regions), ""]
    return lines


__all__ = ["section", "factor_table", "claim_regions", "findings", "cells", "difference", "resolve", "depends_on",
           "has_factors"]
