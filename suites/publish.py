"""`python -m suites publish RUN_DIR`: a finished run, made checkable by a reader of the repository.

It copies into ``results/published/<suite>-<seeds>/`` (``-ep<N>`` after it for a run with
``--episodes N``) what the report is made from, and nothing that names this machine:
- ``records.parquet``: the records, zstd, without ``wall_time`` (the only field two runs of one seed
  may differ in), so publishing a rerun of the same plan on the same machine type gives the same bytes;
- ``timings.csv``: what ``wall_time`` said, one row per block (``suites.execution.estimate.rates``), which the
  dry-run's estimates are made from;
- ``manifest.json``, with this machine's paths cut down to names (a published file names no path here);
- ``artifacts/knowledge-*.json``: the knowledge modules the report describes;
- ``report/``: made by ``report`` from the published folder itself, so that anyone can run
  ``python -m suites report`` on a copy and get ``claims.csv`` and ``headline.md`` back byte for byte
  (``tests/test_published.py``).
Then the generated pages (``suites.pages``: docs/results.md, the README's results block) are written again.
``--partial`` publishes the finished seeds of a run still going or stopped (a long run carried into
the repository before its machine goes away); ``run SUITE --resume`` of that folder unpacks it into
a new run folder and goes on (:func:`suites.store.runs.unpack`).
Like ``check``, it uses two rooms: the execution's block timings and the analysis's report.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from suites.locations import PUBLISHED, checkout
from suites.store.runs import (RunDirError, WALL_TIME_COLUMNS, atomic_write_bytes, check_writable, gather,
                               read_manifest, read_records, write_manifest)

ROOT = checkout() or Path.cwd()  # paths under it are shown relative to it
COMPRESSION = "zstd"


def published_name(manifest: dict) -> str:
    seeds = manifest.get("seeds") or []
    plan = manifest.get("plan") or {}
    count = "auto" if plan.get("adaptive") else str(len(seeds))
    budget = f"-ep{plan['episodes']}" if plan.get("episodes") and not manifest.get("smoke") else ""  # --episodes N
    return f"{manifest['suite']['name']}-{'smoke' if manifest.get('smoke') else count}{budget}"


def _scrub(value, run_dir: Path):
    """Every absolute path of this machine, down to what a reader can use: the run folder's own paths
    relative to it, the checkout's relative to the checkout, the home folder's as ~, others by name."""
    if isinstance(value, dict):
        return {k: _scrub(v, run_dir) for k, v in value.items()}
    if isinstance(value, list):
        return [_scrub(v, run_dir) for v in value]
    if not isinstance(value, str) or not value.startswith("/"):
        return value
    path = Path(value)
    for base, shown in ((run_dir, "RUN_DIR"), (ROOT, "."), (Path.home(), "~")):
        try:
            rest = path.relative_to(base)
        except ValueError:
            continue
        return shown if str(rest) == "." else f"{shown}/{rest}"
    return path.name


def check_publishable(run_dir: Path, manifest: dict, partial: bool = False) -> None:
    status = manifest.get("status")
    if partial:
        if not any((run_dir / "trials").glob("*.parquet")):
            raise RunDirError(f"{run_dir}: no finished trial yet; nothing to publish")
        return
    if status != "finished":
        raise RunDirError(f"{run_dir}: the run's status is {status!r}; only a finished run without failed trials "
                          "is published (--resume it first, or --partial for its finished seeds)")
    if not (run_dir / "records.parquet").exists():
        raise RunDirError(f"{run_dir}: no records.parquet (not a finished run folder)")


def publish(run_dir: Path, to: Path | None = None, force: bool = False, partial: bool = False, log=print) -> Path:
    """``partial``: a run still going (or stopped), its finished seeds only, to
    ``<suite>-<seeds>-partial``; ``run --resume`` of the published folder goes on from them."""
    from suites.analysis.report import make_report
    from suites.execution.estimate.rates import block_timings

    run_dir = Path(run_dir).resolve()
    manifest = read_manifest(run_dir, require=("suite", "status"))
    check_publishable(run_dir, manifest, partial)
    dest = (Path(to) if to is not None else PUBLISHED / (published_name(manifest) + ("-partial" if partial else ""))).resolve()
    if dest.exists() and any(dest.iterdir()):
        if not force:
            raise RunDirError(f"{dest}: already holds a published run (--force replaces it)")
        shutil.rmtree(dest)
    check_writable(dest, "published folder")
    records = gather(run_dir) if partial else read_records(run_dir)  # a partial run's folder is left alone
    timings = block_timings(run_dir, records)
    records = records.drop(columns=[c for c in WALL_TIME_COLUMNS if c in records])
    atomic_write_bytes(dest / "records.parquet", records.to_parquet(index=False, compression=COMPRESSION))
    atomic_write_bytes(dest / "timings.csv", timings.to_csv(index=False, float_format="%.6g").encode())
    shown = _scrub(manifest, run_dir)
    shown["published"] = {"from": run_dir.name, "records_without": WALL_TIME_COLUMNS,
                          "compression": COMPRESSION}
    if partial:
        done = records[["setting", "method", "seed"]].drop_duplicates()
        shown["partial"] = {"status": manifest.get("status"), "finished_trials": len(done),
                            "trials": len(manifest.get("trials") or {})}
        shown["status"] = "partial"
    write_manifest(dest, shown)
    for path in sorted((run_dir / "artifacts").glob("knowledge-*.json")):
        atomic_write_bytes(dest / "artifacts" / path.name, path.read_bytes())
    make_report(dest, log=log)
    size = sum(p.stat().st_size for p in dest.rglob("*") if p.is_file())
    log(f"published {run_dir.name} -> {dest} ({size / 1e6:.1f} MB)")
    return dest

