"""The report of a run folder, from stored records alone: figures, tables, knowledge modules.

``python -m suites report RUN_DIR`` writes ``RUN_DIR/report/``: ``report.md``, one PNG per setting
(return vs episode, mean line and std band over seeds, flat lines for fixed policies) and
``metrics.csv`` (per method and seed: jump-start, final performance, episodes to the task's solved
return). Nothing here trains or depends on wall-clock time, so the same records give the same report.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from suites import metrics  # noqa: E402
from suites.artifacts import load_knowledge  # noqa: E402
from suites.registry import load_methods, load_tasks  # noqa: E402
from suites.results import read_manifest, read_records  # noqa: E402

SMOOTH = 10  # episodes in the moving average drawn in the figures
JUMP_START_EPISODES, FINAL_EPISODES, SOLVED_WINDOW, SOLVED_WITHIN = 20, 50, 20, 200
PALETTE = ["#0173b2", "#de8f05", "#029e73", "#d55e00", "#cc78bc", "#ca9161", "#fbafe4", "#949494"]  # colorblind


def _label(methods: dict, name: str) -> str:
    return methods[name].label if name in methods else name


def per_seed_metrics(train: pd.DataFrame, solved: float) -> pd.DataFrame:
    rows = []
    for (method, seed), run in train.groupby(["method", "seed"], sort=True):
        returns = run.sort_values("episode")["true_return"].to_numpy()
        wall = float(run["wall_time"].max())
        rows.append({
            "method": method,
            "seed": int(seed),
            "episodes": len(returns),
            "jump_start": metrics.jump_start(returns, JUMP_START_EPISODES),
            "final": metrics.final_performance(returns, FINAL_EPISODES),
            "episodes_to_solved": metrics.episodes_to_threshold(returns, solved, SOLVED_WINDOW),
            "knowledge_share": float(np.average(run["knowledge_share"], weights=run["length"])),
            "env_steps": int(run["env_steps"].max()),
            "steps_per_s": float(run["env_steps"].max() / wall) if wall > 0 else float("nan"),
        })
    return pd.DataFrame(rows)


def _mean_std(values: pd.Series, digits: int = 1) -> str:
    values = values.dropna()
    if values.empty:
        return "-"
    return f"{values.mean():.{digits}f} ± {values.std(ddof=0):.{digits}f}"


def summary_table(per_seed: pd.DataFrame, evals: pd.DataFrame, methods: dict, solved: float) -> str:
    lines = [f"| method | jump-start (first {JUMP_START_EPISODES}) | final (last {FINAL_EPISODES}) | "
             f"episodes to {solved:g} ({SOLVED_WINDOW}-ep. mean) | knowledge share | env steps/s |",
             "|---|---|---|---|---|---|"]
    for method, g in per_seed.groupby("method", sort=False):
        reached = g["episodes_to_solved"].notna().sum()
        to_solved = f"{_mean_std(g['episodes_to_solved'], 0)} (reached {reached}/{len(g)})"
        lines.append(f"| {_label(methods, method)} | {_mean_std(g['jump_start'])} | {_mean_std(g['final'])} | "
                     f"{to_solved} | {g['knowledge_share'].mean():.1%} | {g['steps_per_s'].mean():,.0f} |")
    for method, g in evals.groupby("method", sort=False):
        per_seed_mean = g.groupby("seed")["true_return"].mean()
        lines.append(f"| {_label(methods, method)} (fixed policy, {len(g)} episodes) | "
                     f"{_mean_std(per_seed_mean)} | {_mean_std(per_seed_mean)} | - | "
                     f"{g['knowledge_share'].mean():.0%} | - |")
    return "\n".join(lines)


def claims_checks(per_seed: pd.DataFrame) -> list[str]:
    """The checks issue 2 asks for, computed per seed (they say what the data says, pass or not)."""
    out = []
    wide = per_seed.pivot(index="seed", columns="method", values="jump_start")
    if {"ppo", "rlbnk_switch"} <= set(wide.columns):
        both = wide[["ppo", "rlbnk_switch"]].dropna()
        above = int((both["rlbnk_switch"] > both["ppo"]).sum())
        out.append(f"RLBNK-switch jump-start above PPO's in {above}/{len(both)} seeds "
                   f"(switch {both['rlbnk_switch'].mean():.1f} vs PPO {both['ppo'].mean():.1f}).")
    sw = per_seed[per_seed["method"] == "rlbnk_switch"]
    if not sw.empty:
        within = int((sw["episodes_to_solved"] <= SOLVED_WITHIN).sum())
        out.append(f"RLBNK-switch reaches the solved return ({SOLVED_WINDOW}-episode mean) within "
                   f"{SOLVED_WITHIN} episodes in {within}/{len(sw)} seeds.")
    return out


def learning_figure(train: pd.DataFrame, evals: pd.DataFrame, methods: dict, title: str, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(10, 4.6), dpi=120)
    colors = iter(PALETTE)
    for method, g in train.groupby("method", sort=False):
        curves = [metrics.moving_average(run.sort_values("episode")["true_return"].to_numpy(), SMOOTH)
                  for _, run in g.groupby("seed")]
        length = min(len(c) for c in curves)  # align on the episodes every seed has
        stack = np.stack([c[:length] for c in curves])
        mean, std = stack.mean(axis=0), stack.std(axis=0)
        x = np.arange(1, length + 1)
        color = next(colors)
        ax.plot(x, mean, color=color, lw=1.6, label=f"{_label(methods, method)} (n={len(curves)})")
        ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.18, lw=0)
    for method, g in evals.groupby("method", sort=False):
        ax.axhline(g["true_return"].mean(), color=next(colors), ls="--", lw=1.4,
                   label=f"{_label(methods, method)} (mean of {len(g)} episodes)")
    ax.set_xlabel("Episode")
    ax.set_ylabel(f"Return ({SMOOTH}-episode moving average)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def knowledge_section(run_dir: Path, manifest: dict, setting: str, methods: dict) -> list[str]:
    used: dict[str, list[str]] = {}
    for info in manifest.get("trials", {}).values():
        if info["setting"]["name"] == setting and info.get("knowledge"):
            used.setdefault(info["knowledge"], [])
            if info["method"]["name"] not in used[info["knowledge"]]:
                used[info["knowledge"]].append(info["method"]["name"])
    lines = []
    for name, users in sorted(used.items()):
        path = run_dir / "artifacts" / name
        if not path.exists():
            lines.append(f"(knowledge module {name} is missing from the run folder)")
            continue
        module, niw_table, summary = load_knowledge(path)
        lines += [
            f"#### Knowledge module `{name}` (used by {', '.join(_label(methods, m) for m in users)})",
            "",
            f"Estimator {summary['estimator'].upper()}, thresholds from {summary['thresholds_source'].upper()}: "
            + ", ".join(f"{k} = {summary['thresholds'][k]:g}" for k in module.abstraction.names)
            + f". Concept combinations seen in the demonstrations: {summary['combinations_seen']} of "
            f"{summary['combinations_total']}; max p > {summary['switch_threshold']:g} on "
            f"{summary['coverage_on_demos']:.0%} of demonstration states.",
            "",
            "NIW per threshold (argmax in bold; the paper's Table 2 shape):",
            "",
            niw_table.to_markdown(),
            "",
            "What the module knows (concepts -> action confidence, demonstration states seen):",
            "",
            module.explain_markdown(),
            "",
        ]
    return lines


def make_report(run_dir: Path, log=print) -> Path:
    run_dir = Path(run_dir)
    records = read_records(run_dir)
    manifest = read_manifest(run_dir)
    tasks, methods = load_tasks(), load_methods()
    out = run_dir / "report"
    out.mkdir(exist_ok=True)
    suite = manifest["suite"]
    lines = [
        f"# Report: suite `{suite['name']}`" + (" (smoke)" if manifest.get("smoke") else ""),
        "",
        suite.get("description", ""),
        "",
        f"Seeds: {manifest.get('seeds')}. Code: commit {manifest.get('git', {}).get('commit')}"
        + (" (uncommitted changes)" if manifest.get("git", {}).get("dirty") else "")
        + f". Run status: {manifest.get('status')}; wall time {manifest.get('wall_time_s')} s on "
        f"{manifest.get('machine', {}).get('cpus')} CPUs.",
        "",
    ]
    if manifest.get("failed_trials"):
        lines += [f"**Failed trials:** {', '.join(manifest['failed_trials'])}", ""]
    all_metrics = []
    for setting in suite["settings"]:
        name = setting["name"]
        task = tasks[setting["task"]]
        sub = records[records["setting"] == name]
        train, evals = sub[sub["phase"] == "train"], sub[sub["phase"] == "eval"]
        figure = f"fig_{name}.png"
        title = f"{name}: {setting.get('figure') or 'learning curves'} analogue, mean ± std over seeds"
        learning_figure(train, evals, methods, title, out / figure)
        per_seed = per_seed_metrics(train, task.solved_return)
        per_seed.insert(0, "setting", name)
        all_metrics.append(per_seed)
        lines += [f"## Setting `{name}` ({setting.get('figure', '')})", "", f"![{name}]({figure})", "",
                  summary_table(per_seed, evals, methods, task.solved_return), ""]
        checks = claims_checks(per_seed)
        if checks:
            lines += ["Checks:", ""] + [f"- {c}" for c in checks] + [""]
        if not per_seed.empty:
            wide = per_seed.pivot(index="seed", columns="method", values="jump_start")
            lines += ["Jump-start per seed:", "", markdown_table(wide), ""]
        lines += knowledge_section(run_dir, manifest, name, methods)
    table = pd.concat(all_metrics, ignore_index=True) if all_metrics else pd.DataFrame()
    table.to_csv(out / "metrics.csv", index=False, float_format="%.6g")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    log(f"report: {out / 'report.md'}")
    return out / "report.md"


def markdown_table(frame: pd.DataFrame, digits: int = 1) -> str:
    """A DataFrame (index included) as a markdown table, without extra dependencies."""
    cols = [frame.index.name or ""] + [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for idx, row in frame.iterrows():
        cells = [f"{v:.{digits}f}" if isinstance(v, float) else str(v) for v in row.tolist()]
        lines.append(f"| {idx} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
