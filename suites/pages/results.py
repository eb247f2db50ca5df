"""docs/results.md and the README's results block, from the runs in results/published/."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from suites.analysis.claims.results import VERDICTS
from suites.analysis.report import run_command
from suites.store.machines import identity_label, run_identity


def published_runs(published: Path) -> list[Path]:
    """Published run folders (a manifest and a report), the main one first: `all` before `normal`
    before the rest, an adaptive run (the main job's `--seeds auto`) before a fixed one, a whole run
    before a `--partial` one, more seeds first."""
    found = [p for p in sorted(published.iterdir()) if (p / "manifest.json").exists() and (p / "report").is_dir()]

    def rank(p: Path):
        m = json.loads((p / "manifest.json").read_text())
        name = m["suite"]["name"]
        adaptive = bool((m.get("plan") or {}).get("adaptive"))
        return (name != "all", name != "normal", not adaptive, m.get("status") == "partial",
                -len(m.get("seeds") or []), p.name)

    return sorted(found, key=rank)


def verdict_counts(claims: pd.DataFrame) -> str:
    """'3 reproduced, 1 not reproduced, ...' over a claims.csv's claims."""
    counts = claims.drop_duplicates("id")["claim_verdict"].value_counts()
    return ", ".join(f"{int(counts[v])} {v}" for v in VERDICTS if v in counts)


def headline_block(published: Path) -> str:
    """The README's block: the main published run's headline.md, as it is (the test compares them),
    and that run's verdict counts."""
    runs = [p for p in published_runs(published) if (p / "report" / "headline.md").exists()]
    if not runs:
        return "No run is published yet (`python -m suites publish RUN_DIR`).\n"
    text = (runs[0] / "report" / "headline.md").read_text()
    claims = runs[0] / "report" / "claims.csv"
    if claims.exists():
        m = json.loads((runs[0] / "manifest.json").read_text())
        text += (f"\nThe main result, `results/published/{runs[0].name}` (`{run_command(m)}`): "
                 f"{verdict_counts(pd.read_csv(claims))} among the registry's claims "
                 "([docs/results.md](docs/results.md)).\n")
    return text


def all_claims_table(published: Path) -> list[str]:
    """One row per claim of the registry: its verdict in the first published run (main run first)
    that tested it, the estimate of its deciding test with the 95% CI against its bounds, the seeds
    per arm, the run."""
    from suites.definition.claims import load_claims

    tested: dict[str, tuple[str, pd.Series, int]] = {}
    for folder in published_runs(published):
        path = folder / "report" / "claims.csv"
        if not path.exists():
            continue
        frame = pd.read_csv(path)
        if "difference" not in frame:
            continue
        for claim_id, tests in frame.groupby("id", sort=False):
            first = tests.iloc[0]
            if claim_id in tested or first["claim_verdict"] == "not run":
                continue
            # a level claim has no baseline arm (n_baseline 0)
            arms = tests[[c for c in ("n_method", "n_baseline") if c in tests]].replace(0, float("nan")).min(axis=1)
            seeds = int(first["claim_seeds"]) if not pd.isna(first.get("claim_seeds")) else int(arms.min())
            tested[claim_id] = (folder.name, first, seeds)
    claims = load_claims()
    counts = pd.Series([tested[c.id][1]["claim_verdict"] if c.id in tested else "not run" for c in claims])
    lines = ["## Every claim", "",
             f"The {len(claims)} claims of the registry, each from the first run below that tested it (the main "
             "run first): " + ", ".join(f"{int((counts == v).sum())} {v}" for v in VERDICTS if (counts == v).any())
             + ". Estimate: the deciding test's (a single test's difference; for a claim over several tests, "
             "the claim's first), with its 95% bootstrap CI and the bounds its tests are against.", "",
             "| claim | verdict | estimate [95% CI] | bounds | seeds per arm | run |", "|---|---|---|---|---|---|"]
    for c in claims:
        if c.id not in tested:
            lines.append(f"| `{c.id}` | not run | | | | |")
            continue
        run, first, seeds = tested[c.id]
        estimate = (f"{_number(first['difference'])} [{_number(first['ci_low'])}, {_number(first['ci_high'])}]"
                    if not pd.isna(first["difference"]) else "")
        bounds = "" if pd.isna(first.get("bounds")) else str(first["bounds"])
        lines.append(f"| `{c.id}` | {first['claim_verdict']} | {estimate} | {bounds} | {seeds} | `{run}` |")
    return lines + [""]


def rates_block(published: Path) -> str:
    """docs/performance.md's block: per CPU identity, each kind's env steps/s per block of S seeds in the
    published runs' block clocks (learning seconds), which the dry-run's estimate reads on that CPU."""
    from suites.execution.estimate.rates import measured_points, published_timings

    timings = published_timings(published)
    if timings.empty:
        return "No published run has block clocks yet.\n"
    lines = []
    for cpu, rows in timings.groupby("cpu", sort=True):
        points = measured_points(rows)
        sizes = sorted({s for row in points.values() for s in row})
        lines += [f"{rows['cpu_model'].iloc[0]} ({cpu}), from the published {', '.join(sorted(set(rows['run'])))}:", "",
                  "| kind | " + " | ".join(f"S = {s}" for s in sizes) + " |", "|---|" + "---|" * len(sizes)]
        lines += [f"| {kind} | " + " | ".join(f"{points[kind][s]:,.0f}" if s in points[kind] else "" for s in sizes)
                  + " |" for kind in sorted(points)]
        lines.append("")
    return "\n".join(lines)


def protocols_block(published: Path) -> str:
    """docs/choices.md's block: per task, the NIW table each demonstration protocol gives (the run's
    demonstration seed) beside the paper's, the thresholds it picks, and its distance to the paper's
    over the study's seeds (``python -m suites demos-study``)."""
    from suites.definition.registry import load_tasks
    from suites.execution.protocol_study import summary

    paper_tables = {name: task.paper_table for name, task in load_tasks().items()}  # tasks.toml's paper_table
    folder = published / "demo-protocols"
    if not (folder / "niw.csv").exists():
        return "Not measured yet (`python -m suites demos-study`).\n"
    frame = pd.read_csv(folder / "niw.csv")
    meta = json.loads((folder / "study.json").read_text())
    far = summary(frame).set_index(["task", "protocol", "epsilon", "pairs"])
    seeds = int(far["seeds"].max())
    lines = [f"`{' '.join(meta['command'])}` ({meta['at']}, commit `{(meta['git'] or {}).get('commit')}`, "
             f"{meta['cpu']}). NIW by eq. 13 over the paper's grid, of the demonstrations a run uses (seed 0), "
             "the chosen threshold in bold. Distance: the mean over features of the total variation between "
             "the rows scaled to sum 1 (0: the paper's shape, 1: no overlap), mean and standard deviation "
             f"over {seeds} demonstration seeds. Agree: the features whose chosen threshold is the paper's "
             "(seed 0).", ""]
    run = frame[frame["seed"] == frame["seed"].min()]
    for task, rows in run.groupby("task", sort=False):
        feats = list(dict.fromkeys(rows["feature"]))
        first = rows[(rows["protocol"] == rows["protocol"].iloc[0]) & (rows["pairs"] == rows["pairs"].iloc[0])
                     & (rows["epsilon"] == rows["epsilon"].iloc[0])]
        head = [f"{f} ({', '.join(f'{d:g}' for d in first.loc[first['feature'] == f, 'delta'])})" for f in feats]
        lines += [f"{task} (the paper's {paper_tables.get(task) or 'table'}):", "",
                  "| demonstrations | " + " | ".join(head) + " | thresholds | distance | agree |",
                  "|---|" + "---|" * (len(feats) + 3)]

        def cells(sub, column, chosen):
            return [" ".join(f"**{v:.3f}**" if c else f"{v:.3f}" for v, c in
                             zip(sub.loc[sub["feature"] == f, column], sub.loc[sub["feature"] == f, chosen]))
                    for f in feats]

        def picked(sub, chosen):
            return ", ".join(f"{sub.loc[(sub['feature'] == f) & sub[chosen], 'delta'].iloc[0]:g}" for f in feats)

        lines.append("| the paper | " + " | ".join(cells(first, "paper_niw", "paper_chosen"))
                     + f" | {picked(first, 'paper_chosen')} | 0 | {len(feats)}/{len(feats)} |")
        for (protocol, eps, pairs), sub in rows.groupby(["protocol", "epsilon", "pairs"], sort=False):
            d = far.loc[(task, protocol, eps, pairs)]
            agree = int(sum(sub.loc[(sub["feature"] == f) & sub["chosen"], "paper_chosen"].iloc[0] for f in feats))
            name = protocol + (f", epsilon {eps:g}" if eps else "") + f", {pairs} pairs"
            lines.append(f"| {name} | " + " | ".join(cells(sub, "niw", "chosen")) + f" | {picked(sub, 'chosen')} | "
                         f"{d.distance:.3f} ± {d.sd:.3f} | {agree}/{len(feats)} |")
        lines.append("")
    return "\n".join(lines)


def _number(x) -> str:
    return "" if pd.isna(x) else f"{x:+.1f}"


def _claims_table(claims: pd.DataFrame) -> list[str]:
    if "difference" not in claims:  # no claim's settings ran (a suite file of its own): no test rows
        return ["No claim of the paper covers this run's settings."]
    lines = ["Verdicts: " + verdict_counts(claims) + ".", "",
             "| claim | verdict | tests | difference [95% CI] (one test) | seeds per arm needed |", "|---|---|---|---|---|"]
    for claim_id, tests in claims.groupby("id", sort=False):
        first = tests.iloc[0]
        estimate = (f"{_number(first['difference'])} [{_number(first['ci_low'])}, {_number(first['ci_high'])}]"
                    if len(tests) == 1 and not pd.isna(first["difference"]) else "")
        needed = first["claim_seeds_needed"]
        needed = "" if pd.isna(needed) else f"{needed:g} ({first['claim_seeds_verdict']})"
        floor, reason = first.get("claim_seeds_floor"), first.get("claim_seeds_reason")
        if not needed and reason in ("cap floor", "family") and not pd.isna(floor):
            needed = f">= {floor:g} ({reason})"  # the fewest at which any test could decide it
        lines.append(f"| `{claim_id}` | {first['claim_verdict']} | {len(tests)} | {estimate} | {needed} |")
    return lines


def _timings(folder: Path) -> list[str]:
    path = folder / "timings.csv"
    if not path.exists():
        return []
    t = pd.read_csv(path)
    untimed = int(t["seconds"].isna().sum())  # blocks resumed from a published part: their records have no clock
    t = t[t["seconds"] > 0]
    by = t.groupby("learner").agg(blocks=("block", "size"), seconds=("seconds", "sum"), steps=("env_steps", "sum"))
    rows = [f"| {learner} | {int(r.blocks)} | {r.seconds:,.0f} | {r.steps:,.0f} | {r.steps / r.seconds:,.0f} |"
            for learner, r in by.iterrows()]
    note = (f" {untimed} blocks came from a published part of the run, whose records carry no clock, and are left out."
            if untimed else "")
    return [f"Block clocks (`timings.csv`, what the dry-run's rates are read from).{note}", "",
            "| learner | blocks | block-seconds | env steps | env steps/s per block |", "|---|---|---|---|---|", *rows, ""]


def results_page(published: Path, root: Path) -> str:
    lines = ["# Results", "",
             "Generated by `python -m suites docs` from `results/published/`; each folder there was made by "
             "`python -m suites publish RUN_DIR` from a finished run (or with `--partial` from the finished seeds of "
             "one stopped or still going). To check one, copy its folder and run "
             "`python -m suites report COPY`: `report/claims.csv` and `report/headline.md` come back byte for "
             "byte (`tests/test_published.py` does it in CI). How the verdicts are reached: "
             "[claims.md](claims.md).", ""]
    runs = published_runs(published)
    if not runs:
        lines += ["No run is published yet.", ""]
    else:
        lines += all_claims_table(published)
    for folder in runs:
        m = json.loads((folder / "manifest.json").read_text())
        rel = folder.relative_to(root).as_posix()
        env, machine, git = m.get("environment") or {}, m.get("machine") or {}, m.get("git") or {}
        lines += [f"## `{rel}`", "",
                  f"- Command: `{run_command(m)}`; {len(m.get('trials') or {})} trials, status {m.get('status')}.",
                  f"- Code: commit `{git.get('commit')}`" + (" with uncommitted changes" if git.get("dirty") else "")
                  + f"; lock sha256 `{(env.get('lock_sha256') or '')[:16]}`, "
                  f"{len(env.get('differs') or {})} package(s) off the lock.",
                  f"- Machine: {identity_label(run_identity(m))}, {machine.get('cpus')} CPUs; started "
                  f"{m.get('started')}, wall time {m.get('wall_time_s')} s.",
                  f"- Report: [{rel}/report/report.md](../{rel}/report/report.md).", ""]
        headline = folder / "report" / "headline.md"
        if headline.exists():
            lines += [headline.read_text().rstrip(), ""]
        if (folder / "report" / "claims_forest.png").exists():
            lines += [f"![claims of {folder.name}](../{rel}/report/claims_forest.png)", ""]
        if (folder / "report" / "claims.csv").exists():
            lines += _claims_table(pd.read_csv(folder / "report" / "claims.csv")) + [""]
        lines += _timings(folder)
    tables = sorted(p for p in published.glob("*/per_seed.csv"))
    if tables:
        lines += ["## Per-seed tables", "",
                  "Folders that hold only a per-seed table (`validate-stats --data stored` resamples them; "
                  "`results/published/README.md` says where each came from):", ""]
        lines += [f"- `{p.relative_to(root).as_posix()}`" for p in tables]
    return "\n".join(lines).rstrip() + "\n"
