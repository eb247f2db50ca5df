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
from suites.claims import evaluate_claims, load_claims, verdict_markdown  # noqa: E402
from suites.html import markdown_to_html  # noqa: E402
from suites.report_stats import metric_table, pairwise_table  # noqa: E402
from suites.registry import load_methods, load_tasks, noise_setting_name  # noqa: E402
from suites.results import manifest_sha256, read_manifest, read_records  # noqa: E402

SMOOTH = 10  # episodes in the moving average drawn in the figures
JUMP_START_EPISODES, FINAL_EPISODES, SOLVED_WINDOW, SOLVED_WITHIN = 20, 50, 20, 200
PALETTE = ["#0173b2", "#de8f05", "#029e73", "#d55e00", "#cc78bc", "#ca9161", "#949494", "#56b4e9"]  # colorblind


def _label(methods: dict, name: str) -> str:
    return methods[name].label if name in methods else name


def per_seed_metrics(train: pd.DataFrame, solved: float) -> pd.DataFrame:
    """One row per (method, seed) of learning curves: jump-start, final, AUC, episodes to solved."""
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
            "auc": float(returns.mean()),
            "episodes_to_solved": metrics.episodes_to_threshold(returns, solved, SOLVED_WINDOW),
            "knowledge_share": float(np.average(run["knowledge_share"], weights=run["length"])),
            "env_steps": int(run["env_steps"].max()),
            "steps_per_s": float(run["env_steps"].max() / wall) if wall > 0 else float("nan"),
        })
    return pd.DataFrame(rows)


def per_seed_evals(evals: pd.DataFrame) -> pd.DataFrame:
    """One row per (setting, method, seed) of fixed-policy or noise evaluations: their mean return.

    A flat line has no learning curve, so its jump-start, final and AUC are all that mean, which lets
    claims compare learners with fixed policies (e.g. Imitation) on the same metric.
    """
    if evals.empty:
        return pd.DataFrame(columns=["setting", "method", "seed", "eval_return"])
    g = evals.groupby(["setting", "method", "seed"], sort=True)["true_return"].mean().rename("eval_return")
    out = g.reset_index()
    for col in ("jump_start", "final", "auc"):
        out[col] = out["eval_return"]
    return out


def _mean_std(values: pd.Series, digits: int = 1) -> str:
    values = values.dropna()
    if values.empty:
        return "-"
    return f"{values.mean():.{digits}f} ± {values.std(ddof=0):.{digits}f}"


def summary_table(per_seed: pd.DataFrame, evals: pd.DataFrame, methods: dict, solved: float) -> str:
    lines = [f"| method | episodes | jump-start (first {JUMP_START_EPISODES}) | final (last {FINAL_EPISODES}) | "
             f"episodes to {solved:g} ({SOLVED_WINDOW}-ep. mean) | knowledge share | env steps/s |",
             "|---|---|---|---|---|---|---|"]
    for method, g in per_seed.groupby("method", sort=False):
        reached = g["episodes_to_solved"].notna().sum()
        to_solved = f"{_mean_std(g['episodes_to_solved'], 0)} (reached {reached}/{len(g)})"
        lines.append(f"| {_label(methods, method)} | {int(g['episodes'].max())} | {_mean_std(g['jump_start'])} | "
                     f"{_mean_std(g['final'])} | {to_solved} | {g['knowledge_share'].mean():.1%} | "
                     f"{g['steps_per_s'].mean():,.0f} |")
    for method, g in evals.groupby("method", sort=False):
        per_seed_mean = g.groupby("seed")["true_return"].mean()
        lines.append(f"| {_label(methods, method)} (fixed policy) | {len(g)} evaluated | "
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
                label=f"{_label(methods, method)} (n={len(curves)})")
        ax.fill_between(x, mean - std, mean + std, color=colors[method], alpha=0.18, lw=0)
    for method, g in evals.groupby("method", sort=False):
        ax.axhline(g["true_return"].mean(), color=colors[method], ls=_dash(colors[method]), lw=1.3,
                   label=f"{_label(methods, method)} (mean of {len(g)} episodes)")
    ax.set_xlabel("Episode")
    ax.set_ylabel(f"Return ({SMOOTH}-episode moving average)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)


def noise_names(setting: dict) -> list[str]:
    """The evaluation-row settings of a (manifest) setting's noise levels, in Phi order."""
    return [noise_setting_name(setting["name"], phi) for phi in setting.get("noise", [])]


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
                    label=f"{_label(methods, method)} ({g['seed'].nunique()} seeds x "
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


def niw_lines(table, shown: set[str]) -> list[str]:
    """The NIW table (the paper's Tables 2-4 shape), once per setting: modules fitted on the same
    demonstrations share it."""
    text = table.to_markdown()
    if text in shown:
        return ["NIW per threshold: the same table as above (same demonstrations).", ""]
    shown.add(text)
    return ["NIW per threshold (argmax in bold; the paper's Tables 2-4 shape):", "", text, ""]


def knowledge_section(run_dir: Path, manifest: dict, setting: str, methods: dict) -> list[str]:
    used: dict[str, list[str]] = {}
    for info in manifest.get("trials", {}).values():
        if info["setting"]["name"] == setting and info.get("knowledge"):
            used.setdefault(info["knowledge"], [])
            if info["method"]["name"] not in used[info["knowledge"]]:
                used[info["knowledge"]].append(info["method"]["name"])
    lines: list[str] = []
    shown: set[str] = set()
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
            *niw_lines(niw_table, shown),
            "What the module knows (concepts -> action confidence, demonstration states seen):",
            "",
            module.explain_markdown(),
            "",
        ]
    return lines


VERDICTS = ("reproduced", "not reproduced", "inconclusive")


def claim_verdicts(per_seed: pd.DataFrame, claims: list | None = None) -> pd.DataFrame:
    """Verdicts of every registered claim; each figure (id prefix) is its own Holm family."""
    claims = load_claims() if claims is None else claims
    cols = ["setting", "method", "seed"]
    frame = per_seed.dropna(subset=["seed"]) if len(per_seed) else pd.DataFrame(columns=cols)
    families: dict[str, list] = {}
    for claim in claims:
        families.setdefault(claim.id.split("-")[0], []).append(claim)
    tables = [evaluate_claims(frame, family) for family in families.values()]
    return pd.concat(tables, ignore_index=True)


# The README's results table: (setting, metric, row label) x methods, mean ± std over seeds.
HEADLINE_METHODS = ("ppo", "rlbnk_switch", "rlbnk_switch_table2", "rlbnk_concat", "dqfd")
HEADLINE_ROWS = (("cartpole", "jump_start", "CartPole jump-start"), ("cartpole", "final", "CartPole final"),
                 ("catcher", "final", "Catcher final"), ("flappybird", "final", "FlappyBird final"),
                 ("sparse_T100", "final", "sparse T=100 final"), ("pole_length", "final", "pole 3 m final"),
                 ("cart_mass", "final", "cart 10 kg final"))


def headline_markdown(table: pd.DataFrame, manifest: dict, manifest_hash: str, methods: dict) -> str | None:
    """The README's table, with where it came from; None when the run has none of its settings."""
    rows = [r for r in HEADLINE_ROWS if r[0] in set(table.get("setting", ()))]
    if not rows:
        return None
    cols = [m for m in HEADLINE_METHODS if m in set(table["method"])]
    lines = ["| setting | " + " | ".join(_label(methods, m) for m in cols) + " |", "|---|" + "---|" * len(cols)]
    for setting, metric, label in rows:
        sub = table[table["setting"] == setting]
        episodes = sub.loc[sub["method"] == "ppo", "episodes"].max() if "episodes" in sub else float("nan")
        label += f" ({int(episodes)} ep.)" if metric == "final" and episodes == episodes else ""
        cells = []
        for m in cols:
            own = sub.loc[sub["method"] == m]
            cells.append(_mean_std(own[metric]) + (f" ({int(own['episodes'].max())} ep.)" if metric == "final"
                                                   and len(own) and own["episodes"].max() != episodes else ""))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    env = manifest.get("environment") or {}
    lines += ["", f"Mean ± std over seeds {manifest.get('seeds')}; jump-start = first {JUMP_START_EPISODES} episodes, "
              f"final = last {FINAL_EPISODES}. Run: suite `{manifest['suite']['name']}`, commit "
              f"`{(manifest.get('git') or {}).get('commit')}`, manifest sha256 `{manifest_hash[:16]}`, lock sha256 "
              f"`{(env.get('lock_sha256') or '')[:16]}`, {len(env.get('differs') or {})} package(s) off the lock, "
              f"on {(manifest.get('machine') or {}).get('cpu_model')} (torch kernels "
              f"{(manifest.get('compute') or {}).get('torch_cpu_capability')})."]
    return "\n".join(lines) + "\n"


def noise_table(evals: pd.DataFrame, setting: dict, methods: dict) -> str:
    phis = setting["noise"]
    lines = ["| method | " + " | ".join(f"Phi = {p:.2f}" for p in phis) + " |", "|---|" + "---|" * len(phis)]
    for method, g in evals.groupby("method", sort=False):
        cells = []
        for phi in phis:
            r = g[g["setting"] == noise_setting_name(setting["name"], phi)]["true_return"]
            cells.append(f"{r.mean():.1f} ± {r.std(ddof=0):.1f}" if len(r) else "-")
        lines.append(f"| {_label(methods, method)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def make_report(run_dir: Path, log=print) -> Path:
    run_dir = Path(run_dir)
    records = read_records(run_dir)
    manifest = read_manifest(run_dir, require=("suite",))
    tasks, methods = load_tasks(), load_methods()
    claims = load_claims()  # a broken claims file stops the report before it writes anything
    out = run_dir / "report"
    out.mkdir(exist_ok=True)
    suite = manifest["suite"]
    colors = method_colors(dict.fromkeys(m for s in suite["settings"] for m in s["methods"]), methods)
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
        f"Curves are {SMOOTH}-episode moving averages of the true return; jump-start = mean of the first "
        f"{JUMP_START_EPISODES} episodes, final = mean of the last {FINAL_EPISODES}; values are mean ± std "
        "over seeds.",
        "",
    ]
    if manifest.get("failed_trials"):
        lines += [f"**Failed trials:** {', '.join(manifest['failed_trials'])}", ""]
    groups: dict[str, list[dict]] = {}
    for setting in suite["settings"]:
        groups.setdefault(setting.get("suite") or suite["name"], []).append(setting)
    all_metrics = []
    for group, settings in groups.items():
        figure = group_figure(group, settings, records, methods, colors, out)
        lines += [f"## {group}", "", f"![{group}]({figure})", ""]
        for setting in settings:
            name = setting["name"]
            task = tasks[setting["task"]]
            sub = records[records["setting"] == name]
            train, evals = sub[sub["phase"] == "train"], sub[sub["phase"] == "eval"]
            per_seed = per_seed_metrics(train, task.solved_return)
            per_seed.insert(0, "setting", name)
            all_metrics += [per_seed, per_seed_evals(evals)]
            lines += [f"### Setting `{name}` ({setting.get('figure', '')})", "", describe_setting(setting), "",
                      summary_table(per_seed, evals, methods, task.solved_return), ""]
            if setting.get("noise"):
                noisy = records[records["setting"].isin(noise_names(setting)) & (records["phase"] == "eval")]
                all_metrics.append(per_seed_evals(noisy))
                lines += [f"Return under observation noise ({setting['noise_rollouts']} rollouts per trained "
                          "policy and Phi; mean ± std over all rollouts of all seeds):", "",
                          noise_table(noisy, setting, methods), ""]
            if len(per_seed) and per_seed["seed"].nunique() > 1:
                labels = {m: _label(methods, m) for m in per_seed["method"].unique()}
                lines += ["Statistics over seeds (bootstrap CIs with a fixed random state):", "",
                          metric_table(per_seed, labels), ""]
                pairs = pairwise_table(per_seed, labels)
                if pairs:
                    lines += ["Each method against PPO (two-sided tests, Holm-corrected within the setting):", "",
                              pairs, ""]
            checks = claims_checks(per_seed)
            if checks:
                lines += ["Checks:", ""] + [f"- {c}" for c in checks] + [""]
            if not per_seed.empty:
                wide = per_seed.pivot(index="seed", columns="method", values="jump_start")
                lines += ["Jump-start per seed:", "", markdown_table(wide), ""]
            lines += knowledge_section(run_dir, manifest, name, methods)
    table = pd.concat(all_metrics, ignore_index=True) if all_metrics else pd.DataFrame()
    table.to_csv(out / "metrics.csv", index=False, float_format="%.6g")
    headline = headline_markdown(table, manifest, manifest_sha256(run_dir), methods)
    if headline:
        (out / "headline.md").write_text(headline)
    verdicts = claim_verdicts(table, claims)
    verdicts.to_csv(out / "claims.csv", index=False, float_format="%.6g")
    ran = verdicts[verdicts["verdict"] != "not run"]
    claims_lines = ["## Claims", "",
                    "Each claim of the paper's section 5 (`suites/config/claims.toml`) tested on this run: one-sided "
                    "Welch t-test (or a censoring-aware Mann-Whitney test for episodes-to-solved), Holm-corrected "
                    "within each figure, 95% bootstrap CI of the difference (fixed seed). "
                    f"{len(ran)} of {len(verdicts)} claims are covered by this run; "
                    + ", ".join(f"{(ran['verdict'] == v).sum()} {v}" for v in VERDICTS) + ".", "",
                    verdict_markdown(ran) if len(ran) else "(no claim is covered by this run)", ""]
    at = lines.index("## " + next(iter(groups))) if groups else len(lines)
    lines[at:at] = claims_lines
    text = "\n".join(lines) + "\n"
    (out / "report.md").write_text(text)
    (out / "report.html").write_text(markdown_to_html(text, title=f"RLBNK suite report: {suite['name']}"))
    log(f"report: {out / 'report.md'} (and report.html)")
    return out / "report.md"


def describe_setting(setting: dict) -> str:
    parts = [f"Task {setting['task']}, {setting['episodes']} episodes per learning trial"]
    if setting.get("source_physics") != setting.get("physics"):
        parts.append(f"demonstrations and pre-training in {setting['source_physics']}, "
                     f"learning and evaluation in {setting['physics']}")
    elif setting.get("physics"):
        parts.append(f"physics {setting['physics']}")
    if setting.get("sparse_T"):
        parts.append(f"sparse reward every {setting['sparse_T']} steps"
                     + (" (partial window flushed at episode end)" if setting.get("sparse_flush") else
                        " (partial window at episode end dropped)") + "; curves show the true return")
    return "; ".join(parts) + "."


def markdown_table(frame: pd.DataFrame, digits: int = 1) -> str:
    """A DataFrame (index included) as a markdown table, without extra dependencies."""
    cols = [frame.index.name or ""] + [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for idx, row in frame.iterrows():
        cells = [f"{v:.{digits}f}" if isinstance(v, float) else str(v) for v in row.tolist()]
        lines.append(f"| {idx} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
