"""How good the estimate was: a finished run's block clocks and wall time against what the dry-run
of the same plan on the same CPUs expects (``python -m suites calibrate --check RUN_DIR``).

The rates are the ones the estimate uses now (:func:`suites.execution.estimate.rates.current`); if they came
from this very run (it is the published one), the comparison only checks the model's arithmetic.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from suites.execution.estimate import rates as measured
from suites.execution.estimate.cost import estimate_seconds
from suites.execution.provenance import cpu_identity
from suites.execution.estimate.schedule import order, simulate
from suites.store.machines import identity_key, identity_label, run_identity
from suites.store.runs import RunDirError, read_manifest


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}"


def estimate_vs_measured(run_dir: Path, source: measured.Rates | None = None, shown: int = 12) -> str:
    from suites.definition.registry import extended, load_tasks, suite_named
    from suites.execution.plan import blocks, plan

    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    key = manifest.get("plan") or {}
    if manifest.get("status") not in ("finished", "finished with failures") or not manifest.get("wall_time_s"):
        raise RunDirError(f"{run_dir}: not a finished run (status {manifest.get('status')!r})")
    if key.get("seeds") == "auto":
        raise RunDirError(f"{run_dir}: an adaptive run (--seeds auto): its rounds are not one plan")
    file = ((manifest.get("suite") or {}).get("definitions") or {}).get("file")
    suite = suite_named(file or key["suite"])
    published = run_dir / measured.TIMINGS_FILE
    # a published run's records have no wall_time: its block clocks were kept in timings.csv
    timings = pd.read_csv(published) if published.exists() else measured.block_timings(run_dir)
    cpus = measured.run_cpus(manifest)
    with extended(suite.definitions):
        source = source or measured.current()
        tasks = load_tasks()
        the_plan = plan(suite, seeds=key["seeds"], episodes=key.get("episodes"), smoke=bool(key.get("smoke")))
        by_id = {t.id: t for t in the_plan.trials}
        members: dict[str, list] = {}
        for tid, entry in (manifest.get("trials") or {}).items():
            if "block" in entry and tid in by_id:
                members.setdefault(entry["block"], []).append(by_id[tid])
        rows = [(row.block, estimate_seconds(members[row.block], source, tasks), row.seconds)
                for row in timings.itertuples() if row.block in members]
        dry = [estimate_seconds(g, source, tasks) for g in blocks(the_plan.trials, cpus)]
    if not rows:
        raise RunDirError(f"{run_dir}: no finished block to compare")
    est_work, real_work = sum(r[1] for r in rows), sum(r[2] for r in rows)
    ran = [r[1] for r in rows]
    as_ran = simulate([ran[i] for i in order(ran)], cpus).makespan + source.start_up
    dry_run = simulate([dry[i] for i in order(dry)], cpus).makespan + source.start_up
    wall = float(manifest["wall_time_s"])
    lines = [f"{run_dir.name}: {len(rows)} blocks on {cpus} CPUs; rates {source.source}",
             *([f"  (the run ran on {identity_label(run_identity(manifest))}; the rates are this machine's)"]
               if identity_key(run_identity(manifest)) != identity_key(cpu_identity()) else []),
             f"  {'block':<52} {'estimate':>9} {'measured':>9} {'ratio':>6}"]
    for name, est, real in sorted(rows, key=lambda r: -r[2])[:shown]:
        lines.append(f"  {name:<52} {_clock(est):>9} {_clock(real):>9} {est / real if real else float('nan'):>6.2f}")
    if len(rows) > shown:
        lines.append(f"  ... {len(rows) - shown} shorter blocks")
    lines += [f"work: estimated {est_work / 60:.1f} CPU-minutes, measured {real_work / 60:.1f} "
              f"(block clocks); ratio {est_work / real_work:.2f}",
              f"wall: measured {_clock(wall)}; expected {_clock(as_ran)} for the blocks it ran "
              f"({(as_ran - wall) / wall:+.0%}), {_clock(dry_run)} by the dry-run of this plan on {cpus} CPUs "
              f"({(dry_run - wall) / wall:+.0%})"]
    return "\n".join(lines)
