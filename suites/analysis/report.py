"""The report of a run folder, from stored records alone: figures, tables, knowledge modules, claims.

``python -m suites report RUN_DIR`` writes ``RUN_DIR/report/``: ``report.md`` and ``report.html``,
one figure per suite of origin (:mod:`suites.analysis.figures`), ``metrics.csv`` (per method and
seed: jump-start, final performance, episodes to the task's solved return), ``claims.csv`` and,
for a run with the README's settings, ``headline.md``. Nothing here trains or depends on
wall-clock time, so the same records give the same report.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from suites.analysis import sensitivity
from suites.analysis.claims import VERDICTS, evaluate_claims, results_frame, sequential_claims, verdict_markdown
from suites.analysis.claims.conditions import conditions, setting_conditions
from suites.analysis.claims.forest import forest_figure
from suites.analysis.claims.variants import with_variants
from suites.analysis.figures import SMOOTH, group_figure, label, method_colors
from suites.analysis.html import markdown_to_html
from suites.analysis.improvement import poi_figure
from suites.analysis.metrics import per_seed_evals, per_seed_metrics
from suites.analysis.per_seed import per_seed_table
from suites.analysis.report_stats import metric_table, pairwise_table
from suites.analysis.tables import frame_table, markdown_table
from suites.definition.claims import load_claims
from suites.definition.protocol import (EVAL_EPISODES, FINAL_EPISODES, JUMP_START_EPISODES, SOLVED_WINDOW,
                                        SOLVED_WITHIN)
from suites.definition.registry import extended, load_methods, load_tasks
from suites.definition.roles import headline_rows
from suites.store.knowledge import load_knowledge
from suites.store.phases import checkpoint_rows, fixed_policy_rows, noise_rows, training_rows
from suites.store.machines import identity_label, run_cpus, run_identity
from suites.store.runs import manifest_sha256, read_manifest, read_records


def _mean_std(values: pd.Series, digits: int = 1) -> str:
    values = values.dropna()
    if values.empty:
        return "-"
    return f"{values.mean():.{digits}f} ± {values.std(ddof=0):.{digits}f}"


def summary_table(per_seed: pd.DataFrame, fixed: pd.DataFrame, methods: dict, solved: float) -> str:
    """Learners (``per_seed``: per_seed_metrics) and fixed policies (``fixed``: their evaluation rows);
    the greedy column is a learner's last checkpoint and a fixed policy's evaluation, like for like."""
    header = ["method", "episodes", f"jump-start (first {JUMP_START_EPISODES})", f"final (last {FINAL_EPISODES})",
              f"final greedy ({EVAL_EPISODES}-ep. checkpoint)", f"episodes to {solved:g} ({SOLVED_WINDOW}-ep. mean)",
              "knowledge share", "env steps/s"]
    rows = []
    for method, g in per_seed.groupby("method", sort=False):
        reached = g["episodes_to_solved"].notna().sum()
        rows.append([label(methods, method), int(g["episodes"].max()), _mean_std(g["jump_start"]),
                     _mean_std(g["final"]), _mean_std(g["final_eval"]),
                     f"{_mean_std(g['episodes_to_solved'], 0)} (reached {reached}/{len(g)})",
                     f"{g['knowledge_share'].mean():.1%}", f"{g['steps_per_s'].mean():,.0f}"])
    for method, g in fixed.groupby("method", sort=False):
        per_seed_mean = g.groupby("seed")["true_return"].mean()
        rows.append([f"{label(methods, method)} (fixed policy)", f"{len(g)} evaluated", _mean_std(per_seed_mean),
                     _mean_std(per_seed_mean), _mean_std(per_seed_mean), "-", f"{g['knowledge_share'].mean():.0%}",
                     "-"])
    return markdown_table(header, rows)


def claims_checks(per_seed: pd.DataFrame) -> list[str]:
    """Plain-language checks of the jump-start and the 200-episode claims, per seed (they say what the
    data says, pass or not)."""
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


def niw_markdown(table, digits: int = 3) -> str:
    """Two lines per feature (delta, NIW) with the argmax in bold, like the paper's Tables 2-4."""
    width = max(len(row.deltas) for row in table.rows)
    rows = []
    for row in table.rows:
        scores = [f"{s:.{digits}f}" for s in row.scores]
        scores[row.best_index] = f"**{scores[row.best_index]}**"
        rows += [[row.label, "delta", *(f"{d:g}" for d in row.deltas)], ["", "NIW", *scores]]
    return markdown_table(["Feature", "", *(str(i + 1) for i in range(width))], rows)


def knowledge_markdown(module, digits: int = 3) -> str:
    """What a knowledge module knows: concepts -> action confidence, with the demonstration count."""
    rows = module.explain()
    if not rows:
        return "(no demonstrations)"
    return markdown_table(list(rows[0]), [[f"{v:.{digits}f}" if isinstance(v, float) else v for v in row.values()]
                                          for row in rows])


def niw_lines(table, shown: set[str]) -> list[str]:
    """The NIW table, once per setting: modules fitted on the same demonstrations share it."""
    text = niw_markdown(table)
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
            f"#### Knowledge module `{name}` (used by {', '.join(label(methods, m) for m in users)})",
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
            knowledge_markdown(module),
            "",
        ]
    return lines


def claim_results(table: pd.DataFrame, manifest: dict, claims: list, tasks: dict) -> list:
    """Every registered claim (and its copies on stand-in settings) on the run's per-seed ``table``:
    one look at each claim's alpha, or for an adaptive run the replay of its looks with alpha
    spending (the runner decided its rounds with the same function)."""
    claims = with_variants(claims, manifest["suite"]["settings"], tasks)
    adaptive = manifest.get("adaptive")
    if adaptive:
        return sequential_claims(table, claims, adaptive["looks"], adaptive["spending"],
                                 raised=manifest.get("cap_raised") or [])[0]
    return evaluate_claims(table, claims)


def claims_lines(results: list, manifest: dict, forest: str | None = None) -> list[str]:
    ran = [r for r in results if r.verdict != "not run"]
    adaptive = manifest.get("adaptive")
    counts = ", ".join(f"{sum(r.verdict == v for r in ran)} {v}" for v in VERDICTS if v != "not run")
    how = ("Each claim of the paper's section 5 (`suites/config/claims.toml`) is tested as its sentence reads: "
           "superiority by more than a margin for 'outperforms' (the same margin decides both verdicts), "
           "non-inferiority with a margin for 'at least as well' and 'near optimal' (the median seed, sign test), "
           "TOST for 'comparable', a slope difference for 'less influenced', an SD ratio for 'smaller variance', "
           "and a stated count of tests for 'almost all'. The tests are exact or resampling tests that hold on "
           "bounded, tied and skewed returns (permutation and bootstrap-t for means, and near a cap a "
           "binomial bound on the seeds below it); none decides from fewer than 5 seeds an arm or from a zero "
           "standard error, and a test whose arms all sit at the task's largest return on every seed is **tied "
           "at the cap** (the metric cannot separate them; in an adaptive run, only at its last look). An "
           "undecided claim says why: its family cannot decide below some seed count, or its estimate lies "
           "within the margin of its boundary. Each claim "
           "names its protocol: the training curve (sampling policy) for learning-curve claims, greedy "
           "evaluation for final policies and anything compared with a fixed policy. Holm's correction runs "
           "within each figure twice: for the claims (reproduced) and against them (not reproduced), at the "
           "same level, so both verdicts carry the same error rate (docs/claims.md: the tests and their "
           "simulated error rates).")
    if adaptive:
        rounds = adaptive.get("rounds") or []
        how += (f" Seeds were added adaptively: looks at {adaptive['looks']} seeds, each testing at its increment of "
                f"the {adaptive['spending']}-type spending function (a union bound over looks), {len(rounds)} "
                "round(s) run; a claim's verdict is the one of the look that decided it.")
        for raised in manifest.get("cap_raised") or []:
            how += (f" The cap was raised on resume from {raised['from']} to {raised['to']} seeds after "
                    f"{raised.get('after_look', len(raised['looks_before']))} look(s): those looks keep their "
                    "alpha, and the later looks share only what was left.")
    lines = ["## Claims", "", how, "",
             f"{len(ran)} of {len(results)} claims are covered by this run: {counts}.", ""]
    if forest:
        lines += [f"![Claim verdicts]({forest})", "",
                  "Each claim's deciding test: its estimate and 95% bootstrap CI, the dashed boundary its verdicts "
                  "are tested against, coloured by verdict; one panel per figure and unit.", ""]
    return lines + [verdict_markdown(ran, adaptive=bool(adaptive)) if ran else "(no claim is covered by this run)", ""]


def conditions_lines(manifest: dict, tasks: dict) -> list[str]:
    """The report's table of what the verdicts rest on, per setting (``claims.csv``: per test)."""
    rows = [[s["name"], *setting_conditions(s, tasks[s["task"]]).values()] for s in manifest["suite"]["settings"]
            if s["task"] in tasks]
    if not rows:
        return []
    return ["### What the verdicts rest on", "",
            "The choices the paper leaves silent, as this run made them (docs/choices.md): a verdict holds for "
            "these, and `claims.csv` names them per test (`conditions`, with each knowledge module's estimator, "
            "thresholds and Lambda). The demonstrations count only for the methods that use them.", "",
            markdown_table(["setting", "demonstrations", "episode limit", "budget"], rows), ""]


# The README's results table: (setting, metric, row label) x methods, mean ± std over seeds.
HEADLINE_METHODS = ("ppo", "rlbnk_switch", "rlbnk_switch_table2", "rlbnk_concat", "dqfd")
HEADLINE_ROWS = headline_rows()  # suites/config/roles.toml's `headline`


def run_command(manifest: dict) -> str:
    """The command that made the run, without its folders (``--out``, ``--resume``: this machine's paths)."""
    argv, shown = list(manifest.get("command") or [])[1:], []
    while argv:
        arg = argv.pop(0)
        if arg in ("--out", "--resume", "--cache-dir") and argv:
            argv.pop(0)
        elif not arg.startswith(("--out=", "--resume=", "--cache-dir=")):
            shown.append(arg)
    return " ".join(["python -m suites", *shown])


def headline_markdown(table: pd.DataFrame, manifest: dict, manifest_hash: str, methods: dict) -> str | None:
    """The README's table, with where it came from; None when the run has none of its settings."""
    rows = [r for r in HEADLINE_ROWS if r[0] in set(table.get("setting", ()))]
    if not rows:
        return None
    cols = [m for m in HEADLINE_METHODS if m in set(table["method"])]
    body = []
    for setting, metric, row_label in rows:
        sub = table[table["setting"] == setting]
        episodes = sub.loc[sub["method"] == "ppo", "episodes"].max() if "episodes" in sub else float("nan")
        row_label += f" ({int(episodes)} ep.)" if metric == "final" and episodes == episodes else ""
        cells = []
        for m in cols:
            own = sub.loc[sub["method"] == m]
            cells.append(_mean_std(own[metric]) + (f" ({int(own['episodes'].max())} ep.)" if metric == "final"
                                                   and len(own) and own["episodes"].max() != episodes else ""))
        body.append([row_label, *cells])
    env = manifest.get("environment") or {}
    lines = [markdown_table(["setting", *(label(methods, m) for m in cols)], body)]
    shown = table[table["setting"].isin([r[0] for r in rows]) & table["method"].isin(cols)]
    counts = shown.groupby(["setting", "method"])["seed"].nunique() if "seed" in shown else pd.Series(dtype=int)
    over = (f"seeds {manifest.get('seeds')}" if counts.empty or counts.min() == counts.max() else
            f"each arm's seeds ({int(counts.min())} to {int(counts.max())}: an adaptive run adds seeds only to the "
            "arms of undecided claims)")
    partial = manifest.get("partial")
    stopped = (f" Published with --partial: {partial['finished_trials']} of its {partial['trials']} planned trials "
               f"finished (status {partial['status']})." if partial else "")
    lines += ["", f"Mean ± std over {over}; jump-start = first {JUMP_START_EPISODES} episodes, "
              f"final = last {FINAL_EPISODES}. Run: `{run_command(manifest)}`, {_clock(float(manifest.get('wall_time_s') or 0))} wall "
              f"on {run_cpus(manifest)} CPUs, manifest sha256 "
              f"`{manifest_hash[:16]}` (its commit and packages), lock sha256 "
              f"`{(env.get('lock_sha256') or '')[:16]}`, {len(env.get('differs') or {})} package(s) off the lock, "
              f"on {identity_label(run_identity(manifest))}: its digits are its kernels' (a CPU whose manifest "
              f"names the same kernels reproduces them).{stopped}"]
    return "\n".join(lines) + "\n"


def noise_table(evals: pd.DataFrame, setting: dict, methods: dict) -> str:
    rows = []
    for method, g in evals.groupby("method", sort=False):
        cells = []
        for phi in setting["noise"]:
            r = g[g["noise_phi"] == phi]["true_return"]  # ``evals``: the setting's noise rows
            cells.append(f"{r.mean():.1f} ± {r.std(ddof=0):.1f}" if len(r) else "-")
        rows.append([label(methods, method), *cells])
    return markdown_table(["method", *(f"Phi = {p:.2f}" for p in setting["noise"])], rows)


def _clock(seconds) -> str:
    """A run's wall time as m:ss, as the headline and the progress lines give it (its manifest keeps
    the float seconds)."""
    if not isinstance(seconds, (int, float)):
        return "unknown"
    seconds = int(round(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}"


def make_report(run_dir: Path, log=print) -> Path:
    run_dir = Path(run_dir)
    records = read_records(run_dir)
    manifest = read_manifest(run_dir, require=("suite",))
    with extended(manifest["suite"].get("definitions")):  # a suite file's own tasks and methods, from the manifest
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
        + f". Run status: {manifest.get('status')}; wall time {_clock(manifest.get('wall_time_s'))} on "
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
        crossed = sensitivity.has_factors(settings)  # dozens of cells: the sensitivity section shows them
        if not crossed:
            figure = group_figure(group, settings, records, methods, colors, out)
            lines += [f"## {group}", "", f"![{group}]({figure})", ""]
        for setting in settings:
            name = setting["name"]
            task = tasks[setting["task"]]
            fixed = fixed_policy_rows(records, name)  # a learner's checkpoints are in its per-seed final_eval
            per_seed = per_seed_metrics(training_rows(records, name), task.solved_return,
                                        checkpoint_rows(records, name))
            per_seed.insert(0, "setting", name)
            all_metrics += [per_seed, per_seed_evals(fixed)]
            if crossed:
                continue
            lines += [f"### Setting `{name}` ({setting.get('figure', '')})", "", describe_setting(setting), "",
                      summary_table(per_seed, fixed, methods, task.solved_return), ""]
            if setting.get("noise"):
                noisy = noise_rows(records, setting)
                all_metrics.append(per_seed_evals(noisy))
                lines += [f"Return under observation noise ({setting['noise_rollouts']} rollouts per trained "
                          "policy and Phi; mean ± std over all rollouts of all seeds):", "",
                          noise_table(noisy, setting, methods), ""]
            if len(per_seed) and per_seed["seed"].nunique() > 1:
                labels = {m: label(methods, m) for m in per_seed["method"].unique()}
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
                lines += ["Jump-start per seed:", "", frame_table(wide), ""]
            lines += knowledge_section(run_dir, manifest, name, methods)
    table = pd.concat(all_metrics, ignore_index=True) if all_metrics else pd.DataFrame()
    table.to_csv(out / "metrics.csv", index=False, float_format="%.6g")
    crossed = sensitivity.has_factors(suite["settings"])  # a panel per cell would be unreadable
    poi = poi_figure(table, out, methods, [s["name"] for s in suite["settings"]]) if len(table) and not crossed else None
    if poi:
        lines += ["## Probability of improvement over PPO", "", f"![P(X > PPO)]({poi})", "",
                  "P(X > PPO): the chance that a random seed of method X ends above a random seed of PPO (ties "
                  "count half), on each seed's final return (greedy evaluation where the run has it; a fixed "
                  "policy's evaluation mean), with 95% stratified bootstrap CIs over seeds; an interval clear of "
                  "the 0.5 line means X beats (right) or trails (left) PPO in that setting.", ""]
    headline = headline_markdown(table, manifest, manifest_sha256(run_dir), methods)
    if headline:
        (out / "headline.md").write_text(headline)
    solved = {name: t.solved_return for name, t in tasks.items()}
    caps = {name: t.max_return for name, t in tasks.items()}
    seed_table = per_seed_table(records, suite["settings"], solved, caps)  # what the claims and cells are tested on
    seed_table.to_csv(out / "per_seed.csv", index=False)  # what `validate-stats --per-seed` resamples
    results = claim_results(seed_table, manifest, claims, tasks)
    frame = results_frame(results)
    if "settings" in frame:  # what each test's verdict rests on (docs/choices.md)
        frame["conditions"] = [
            conditions(s.split(", ") if isinstance(s, str) else [], [m for m in (method, base) if isinstance(m, str)],
                       manifest, tasks, methods) for s, method, base in zip(frame["settings"], frame["method"],
                                                                            frame["baseline"])]
    frame.to_csv(out / "claims.csv", index=False, float_format="%.6g")
    claims_text = claims_lines(results, manifest, forest_figure(results, out)) + conditions_lines(manifest, tasks)
    if crossed:
        lines += sensitivity.section(seed_table, suite["settings"], tasks, methods, claims, out)
    at = next((i for i, line in enumerate(lines) if line.startswith("## ")), len(lines))
    lines[at:at] = claims_text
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
