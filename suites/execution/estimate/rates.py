"""Measured speeds for the estimate: env steps/s of a block of S seeds on one core, episode lengths,
a run's start-up, from measured records only.

Where they come from, first found first (:func:`current`):

1. ``suites calibrate`` (:mod:`suites.execution.estimate.calibrate`): each learner timed on this machine at a few
   S, kept in the cache folder (``<cache>/rates.json``). A short timing runs faster than a full
   block (DQfD's replay fills, episodes lengthen), so where a published run was made on the same
   CPU model its in-run speed at its S scales the calibrated curve.
2. A published run, ``results/published/*/timings.csv`` (:func:`block_timings` of a finished run):
   each block's env steps, clock and seeds, and the run's wall time; the package carries their
   concatenation (``suites/measured/timings.csv``, :func:`measured_timings`).
3. Neither: ``suites/config/costs.toml``, rates measured on another machine type, and the estimate
   says it is uncalibrated.

Episode lengths come from the published runs' records when they hold the (setting, method) or
(task, method), else from costs.toml, else half the task's step limit. Between the S a source
measured, rates are interpolated; beyond, scaled by the batching gain of the calibration (or of
costs.toml, which holds the benchmarks' S = 1, 5, 10, 20).
"""

from __future__ import annotations

import bisect
import json
import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from suites import learners
from suites.definition.plugins import is_plugin
from suites.definition.registry import CONFIG_DIR
from suites.locations import CACHE, MEASURED_TIMINGS
from suites.store import phases
from suites.store.machines import run_cpus  # noqa: F401 (re-exported: a finished run's CPUs)
from suites.store.runs import read_manifest, read_records

if TYPE_CHECKING:  # annotations only: pandas is imported where frames are made
    import pandas as pd

COSTS_FILE = CONFIG_DIR / "costs.toml"
CACHE_FILE = "rates.json"  # in the cache folder (locations.CACHE, or --cache-dir)
TIMINGS_FILE = "timings.csv"
FORMAT = 1  # of rates.json: bumped when its fields change, so an old file is not misread


def kind(method) -> str:
    """What sets a block's speed: its learner's speed kind (``Learner.speed``) and, for a learner a guide
    steers, the RLBNK guide it consults every step (a plug-in counts as PPO). ``method``: a Method or a
    manifest dict."""
    get = method.get if isinstance(method, dict) else lambda k: getattr(method, k)
    if is_plugin(get("learner")):
        return "ppo"
    guide = get("guide")
    speed = learners.get(get("learner")).speed
    return speed if guide in (None, "", "none") else f"{speed}_{guide}"


def _base(name: str) -> str:
    return "ppo" if name.startswith("ppo") else name


# ---------------------------------------------------------------- a finished run's blocks

def block_timings(run_dir: Path, records: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per block of a finished run: what it ran (block, setting, task, method, learner, kind,
    seeds = S, episodes per seed) and what that took: ``env_steps`` of training (a fixed policy: of its
    evaluation episodes), ``seconds`` (from the block's start in its worker to its last row), of which
    ``set_up_seconds`` (before the learner's clock starts: BC's fit, PPO-finetune's pre-training,
    loading), ``checkpoint_seconds`` (greedy checkpoints, ``checkpoint_steps``) and ``noise_seconds``;
    ``learn_seconds`` is the rest. The run's CPUs and wall time (``run_cpus``, ``run_seconds``), the
    ``cpu_model`` and the CPU identity (``cpu``: ``provenance.identity_key`` of the block's worker, or of
    the run's machine) repeat on every row, so the file is whole on its own.

    The learner's clock is ``EpisodeRecord.wall_time``; the set-up comes from the worker's info. A
    run from before the worker measured it has ``set_up_seconds`` NaN and ``seconds`` on the learner's
    clock alone: its set-up is then in the run's start-up (:func:`start_up`)."""
    import pandas as pd  # in the functions that make frames: the command line's start-up stays without it

    from suites.store.machines import identity_key, run_identity

    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    records = read_records(run_dir) if records is None else records  # given: a run still going (publish --partial)
    machine = manifest.get("machine") or {}
    run_cpu = identity_key(run_identity(manifest))
    looks = (((manifest.get("plan") or {}).get("adaptive")) or {}).get("looks")  # an adaptive run's rounds
    by_block: dict[str, list[dict]] = {}
    for entry in (manifest.get("trials") or {}).values():
        if "block" in entry:
            by_block.setdefault(entry["block"], []).append(entry)
    rows = []
    for block, entries in by_block.items():
        first = entries[0]
        setting, method = first["setting"], first["method"]
        seeds = sorted(e["seed"] for e in entries)
        mine = records[(records["method"] == method["name"]) & records["seed"].isin(seeds)]
        own = mine[mine["setting"] == setting["name"]]
        if own.empty:
            continue  # the block did not finish: nothing of it to time
        train = own[own["phase"] == "train"]
        checks = phases.checkpoint_rows(own, setting["name"])
        noise = phases.noise_rows(mine, setting)
        trains = not train.empty
        if trains:
            steps = int(train.groupby("seed")["env_steps"].max().sum())
        else:
            steps = int(phases.fixed_policy_rows(own, setting["name"])["length"].sum())
        check_s = _checkpoint_seconds(train, checks)
        ends = train.groupby("seed")["wall_time"].max() if trains else own.groupby("seed")["wall_time"].max()
        noise_s = float(sum(max(float(rows["wall_time"].max()) - float(ends.get(seed, 0.0)), 0.0)
                            for seed, rows in noise.groupby("seed")))
        clock = float(pd.concat([own["wall_time"], noise["wall_time"]]).max())
        known = [float(e["worker"]["set_up_s"]) for e in entries if "set_up_s" in (e.get("worker") or {})]
        set_up = max(known) if known else math.nan
        last = max((e["worker"] for e in entries if "cpu_s" in (e.get("worker") or {})),
                   key=lambda w: w["run_s"], default=None)  # the last seed's message: the block's clocks
        cpu_share = float(last["cpu_s"]) / float(last["run_s"]) if last and float(last["run_s"]) > 0 else math.nan
        rows.append({
            "block": block, "setting": setting["name"], "task": setting["task"], "method": method["name"],
            "learner": method["learner"], "kind": kind(method), "seeds": len(seeds),
            "episodes": int(first.get("episodes") or (method.get("eval_episodes") if not trains else 0)),
            "env_steps": steps, "seconds": clock + (0.0 if math.isnan(set_up) else set_up),
            "checkpoint_steps": int(checks["length"].sum()),
            "checkpoint_seconds": check_s, "noise_steps": int(noise["length"].sum()), "noise_seconds": noise_s,
            "learn_seconds": max(clock - check_s - noise_s, 1e-9), "set_up_seconds": set_up,
            "mean_length": float(train["length"].mean() if trains else own["length"].mean()),
            "cpu_model": (first.get("worker") or {}).get("cpu_model") or machine.get("cpu_model", ""),
            "cpu": (first.get("worker") or {}).get("cpu") or run_cpu,
            "run_cpus": run_cpus(manifest), "run_seconds": float(manifest.get("wall_time_s") or math.nan),
            "cpu_share": cpu_share, "round": bisect.bisect_right(looks, seeds[0]) if looks else math.nan,
        })
    return pd.DataFrame(rows, columns=TIMING_COLUMNS)


TIMING_COLUMNS = ["block", "setting", "task", "method", "learner", "kind", "seeds", "episodes", "env_steps",
                  "seconds", "checkpoint_steps", "checkpoint_seconds", "noise_steps", "noise_seconds",
                  "learn_seconds", "set_up_seconds", "mean_length", "cpu_model", "cpu", "run_cpus", "run_seconds",
                  "cpu_share", "round"]
SHARED = 0.8  # a block whose process had less CPU than this share of its clock ran beside other work


def _checkpoint_seconds(train: pd.DataFrame, checks: pd.DataFrame) -> float:
    """Seconds the block waited on greedy checkpoints: each runs from the training row it follows to
    its own rows' ``wall_time`` (``suites.analysis.regression.checkpoint_seconds`` reads it so too)."""
    if checks.empty:
        return 0.0
    at = train.set_index(["seed", "episode"])["wall_time"]
    ends = checks.groupby(["seed", "after_episode"])["wall_time"].max()
    starts = at.reindex(ends.index)
    return float((ends - starts).clip(lower=0).fillna(0).sum())


# ---------------------------------------------------------------- the rates

@dataclass
class Rates:
    """Env steps/s per (kind, S) and what else the estimate needs, with where they came from."""

    source: str  # one phrase for the dry-run's last line
    calibrated: bool  # measured on this machine type, not the fallback table
    points: dict[str, dict[int, float]]  # kind -> {S: env steps/s}; kinds: ppo, ppo_switch, ..., dqfd, eval, checkpoint
    gain: dict[str, dict[int, float]]  # kind -> {S: rate}: only the shape in S counts
    fit: dict[str, float] = field(default_factory=dict)  # learner -> seconds per demonstration pair and seed
    lengths: dict[tuple[str, str], float] = field(default_factory=dict)  # (setting or task, method) -> steps
    start_up: float = 0.0  # seconds of a run outside its blocks (Ray, artifacts, workers)
    # (setting or task, method) -> {episodes per seed: mean length}: a learner's episodes grow as it learns,
    # so a run of 100 episodes says little about one of 1000
    lengths_at: dict[tuple[str, str], dict[int, float]] = field(default_factory=dict)

    def rate(self, name: str, seeds: int, task: str | None = None) -> float:
        """Env steps/s of a block of ``seeds`` seeds of this kind on one core, in ``task`` where a run
        measured it there (a PLE game steps slower than CartPole)."""
        # a kind nobody measured: its learner's; a checkpoint's or noise rollout's: a fixed policy's
        wider = (name, _base(name), *(("eval",) if name in ("checkpoint", "noise") else ()), "ppo")
        for key in dict.fromkeys(((f"{name}@{task}",) if task else ()) + wider):
            if self.points.get(key):
                plain = key.split("@")[0]
                own = self.gain.get(plain) or {}  # a curve of one S has no shape: the learner's then (calibrate
                # times each guide at one S)
                return _along(self.points[key], seeds, own if len(own) >= 2 else self.gain.get(_base(plain)) or {})
        raise KeyError(f"no rate for {name!r}")

    def length(self, setting: str, task: str, method: str, episodes: int | None = None) -> float | None:
        """Mean episode length; with ``episodes``, that of the measured budget nearest to it (by ratio)."""
        for key in ((setting, method), (task, method)):
            if episodes and self.lengths_at.get(key):
                budgets = self.lengths_at[key]
                return budgets[min(budgets, key=lambda e: (abs(math.log(e / episodes)), -e))]
            if key in self.lengths:
                return self.lengths[key]
        return None


def _along(points: dict[int, float], seeds: int, gain: dict[int, float]) -> float:
    """``points`` at ``seeds``: interpolated between measured S; beyond them, the nearest measured
    rate times the batching gain from there (flat without a gain curve)."""
    sizes = sorted(points)
    if sizes[0] <= seeds <= sizes[-1]:
        return float(np.interp(seeds, sizes, [points[s] for s in sizes]))
    near = sizes[0] if seeds < sizes[0] else sizes[-1]
    if len(gain) < 2:
        return float(points[near])
    g = sorted(gain)
    curve = lambda s: float(np.interp(s, g, [gain[k] for k in g]))  # noqa: E731 (flat beyond its own ends)
    return float(points[near] * curve(seeds) / curve(near))


@lru_cache(maxsize=1)
def fallback_table() -> dict:
    with open(COSTS_FILE, "rb") as fh:
        return tomllib.load(fh)


def _table_points() -> dict[str, dict[int, float]]:
    table = fallback_table()["rates"]
    return {name: {int(k): float(v) for k, v in row.items()} for name, row in table.items()}


def fallback_lengths() -> dict[tuple[str, str], float]:
    return {(task, method): float(v) for task, row in fallback_table()["lengths"].items() for method, v in row.items()}


def measured_timings() -> pd.DataFrame:
    """The package's copy of :func:`published_timings` (``suites docs`` writes it), so an installed
    copy estimates from the published runs as a checkout does."""
    import pandas as pd

    if not MEASURED_TIMINGS.exists():
        return pd.DataFrame(columns=[*TIMING_COLUMNS, "run"])
    return pd.read_csv(MEASURED_TIMINGS)


def published_timings(root: Path) -> pd.DataFrame:
    """Every published run's ``timings.csv`` under ``root``, with its run's name; a file from before
    the CPU identity was recorded gets its run's (``provenance.run_identity``: the parts its manifest
    has)."""
    import pandas as pd

    from suites.store.machines import identity_key, run_identity

    frames = []
    for f in sorted(Path(root).glob(f"*/{TIMINGS_FILE}")):
        frame = pd.read_csv(f).assign(run=f.parent.name)
        if "cpu" not in frame:
            manifest = read_manifest(f.parent) if (f.parent / "manifest.json").exists() else {}
            frame["cpu"] = identity_key(run_identity(manifest))
        frames.append(frame)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=[*TIMING_COLUMNS, "run"])


def measured_points(timings: pd.DataFrame) -> dict[str, dict[int, float]]:
    """Kind -> {S: training steps / learning seconds}; "checkpoint" at EVAL_EPISODES rows.

    Each run's blocks are pooled, and of several runs the fastest counts: another process on the
    CPUs only ever slows a block, so a run made beside other work (its timings are still its own)
    would make the estimate of an idle machine too long, and the fastest run is the closest to one.
    A block that says it shared its CPU (``cpu_share`` below SHARED: its process's CPU seconds against
    its clock; runs from before have none) does not count at all."""
    from suites.definition.protocol import EVAL_EPISODES

    if "cpu_share" in timings:
        timings = timings[~(timings["cpu_share"] < SHARED)]  # NaN (not measured) stays
    out: dict[str, dict[int, float]] = {}

    def keep(name: str, at: int, steps: float, seconds: float) -> None:
        if seconds > 0 and steps > 0:
            row = out.setdefault(name, {})
            row[at] = max(row.get(at, 0.0), float(steps / seconds))

    by_run = timings.groupby("run") if "run" in timings else [(None, timings)]
    for _, run in by_run:
        timed = run[run["learn_seconds"].notna()]  # a block resumed from a published part has no clock
        for by in (["kind"], ["kind", "task"]):  # a kind over all tasks, and in each task ("dqfd@catcher")
            for keys, rows in timed.groupby([*by, "seeds"]):
                keep("@".join(keys[:-1]), int(keys[-1]), rows["env_steps"].sum(), rows["learn_seconds"].sum())
        for name, steps, seconds, at in (("checkpoint", "checkpoint_steps", "checkpoint_seconds", EVAL_EPISODES),
                                         ("noise", "noise_steps", "noise_seconds", 1)):
            timed = run[run[seconds] > 0]
            keep(name, at, timed[steps].sum(), timed[seconds].sum())
    return out


def _mean_lengths(timings: pd.DataFrame, *by: str) -> dict[tuple, float]:
    """Mean episode length, weighted by episodes, keyed (setting or task, method, *by)."""
    if timings.empty:
        return {}
    t = timings.assign(steps=timings["mean_length"] * timings["episodes"] * timings["seeds"],
                       n=timings["episodes"] * timings["seeds"])
    out = {}
    for col in ("task", "setting"):
        sums = t.groupby([col, "method", *by])[["steps", "n"]].sum()
        out.update({key: float(r.steps / r.n) for key, r in sums.iterrows() if r.n > 0})
    return out


def measured_lengths(timings: pd.DataFrame) -> dict[tuple[str, str], float]:
    """Mean episode length by (setting, method) and by (task, method), weighted by episodes."""
    return _mean_lengths(timings)


def budget_lengths(timings: pd.DataFrame) -> dict[tuple[str, str], dict[int, float]]:
    """:func:`measured_lengths` per measured budget (episodes per seed): ``{key: {episodes: length}}``."""
    out: dict[tuple[str, str], dict[int, float]] = {}
    for (key, method, episodes), length in _mean_lengths(timings, "episodes").items():
        out.setdefault((key, method), {})[int(episodes)] = length
    return out


def start_up(timings: pd.DataFrame) -> float:
    """A run's seconds outside its blocks: its wall time minus its blocks' seconds list-scheduled on its
    CPUs (the median over published runs; 0 when none says). Runs whose blocks carry their set-up
    are preferred: in an older run's gap sit its blocks' set-ups too (BC's fits, for one). An adaptive
    run's rounds are scheduled one after another and its gap shared among them: each round is a
    plan of its own, with a start and a look (counted whole, the 6 rounds of the main job made a
    5-seed plan's start-up 1:31 against about 0:25)."""
    from suites.execution.estimate.schedule import simulate

    if "run" in timings and "set_up_seconds" in timings and timings["set_up_seconds"].notna().any():
        timings = timings[timings.groupby("run")["set_up_seconds"].transform(lambda s: s.notna().all())]
    gaps = []
    for _, rows in timings.groupby("run") if "run" in timings else []:
        wall = float(rows["run_seconds"].iloc[0])
        if math.isfinite(wall) and rows["seconds"].notna().all():  # every block timed (none from a published part)
            cpus = int(rows["run_cpus"].iloc[0])
            rounds = [r for _, r in rows.groupby("round")] if "round" in rows and rows["round"].notna().all() \
                else [rows]
            busy = sum(simulate(sorted(r["seconds"], reverse=True), cpus).makespan for r in rounds)
            gaps.append(max(wall - busy, 0.0) / len(rounds))
    return float(np.median(gaps)) if gaps else 0.0


def read_cache(cache_dir: Path) -> dict | None:
    path = Path(cache_dir) / CACHE_FILE
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("format") == FORMAT else None


def write_cache(cache_dir: Path, data: dict) -> Path:
    from suites.store.runs import atomic_write_bytes

    path = Path(cache_dir) / CACHE_FILE
    atomic_write_bytes(path, json.dumps({"format": FORMAT, **data}, indent=1, sort_keys=True).encode())
    return path


def default_cache() -> Path:
    return CACHE


def load(cache_dir: Path | None = None, published: Path | None = None, cpu: str | None = None) -> Rates:
    """The rates the estimate uses now (see the module's docstring for the order). ``cpu``: this
    machine's identity (``provenance.identity_key``); only a cache and published runs of the same
    identity count as this machine's. Another CPU's rates, even under the same model name, are used
    only as an estimate that says so (UNCALIBRATED, and the factor it assumes)."""
    from suites.execution.provenance import cpu_identity, identity_key

    here = cpu or identity_key(cpu_identity())
    cache = read_cache(cache_dir if cache_dir is not None else default_cache())
    if cache is not None and cache.get("cpu") != here:
        cache = None  # a shared cache folder calibrated on another CPU
    timings = published_timings(published) if published is not None else measured_timings()
    same = timings[timings["cpu"] == here]
    table = _table_points()
    table_fit = {k: float(v) for k, v in fallback_table().get("fit", {}).items()}
    lengths = {**fallback_lengths(), **measured_lengths(timings)}
    at_budget, gap = budget_lengths(timings), start_up(same if not same.empty else timings)
    runs = lambda t: ", ".join(sorted(set(t["run"])))  # noqa: E731
    if cache is not None:
        points = {name: {int(k): float(v) for k, v in row.items()} for name, row in cache["rates"].items()}
        scale = in_run_scale(points, measured_points(same)) if not same.empty else {}
        # the calibration is CartPole's; a task the published run measured keeps its in-run ratio to it
        tasks = {name: points.get(name.split("@")[0]) or points.get(_base(name.split("@")[0])) for name in scale}
        scaled = {name: {s: r * scale.get(name, 1.0) for s, r in row.items()} for name, row in points.items()}
        scaled.update({name: {s: r * scale[name] for s, r in curve.items()} for name, curve in tasks.items()
                       if "@" in name and curve})
        note = (f", scaled to in-run speed by the published {runs(same)}" if scale
                else " (no published run on this CPU: short timings, a full run may be slower)")
        return Rates(f"calibrated on this machine ({cache.get('at', '?')}, `suites calibrate`){note}", True,
                     scaled, points, {**table_fit, **cache.get("fit", {})}, lengths, gap, at_budget)
    hint = f"assumed 1.00x on this CPU ({here}); `python -m suites calibrate` (about a minute) measures its own"
    if not same.empty and measured_points(same):
        return Rates(f"measured in the published {runs(same)} on this CPU, {same['cpu_model'].iloc[0]} ({here})", True,
                     {**table, **measured_points(same)}, table, table_fit, lengths, gap, at_budget)
    measured = measured_points(timings)
    if measured:
        others = [f"{name} ({key}) measured in the published {runs(t)}"  # each CPU with its own runs
                  for (name, key), t in timings.groupby([timings["cpu_model"].astype(str), "cpu"], sort=True)]
        return Rates(f"UNCALIBRATED: rates of {'; '.join(others)}, " + hint, False, {**table, **measured}, table,
                     table_fit, lengths, gap, at_budget)
    return Rates("UNCALIBRATED: suites/config/costs.toml, rates of another machine type, " + hint, False, table,
                 table, table_fit, lengths, 0.0)


def in_run_scale(calibrated: dict[str, dict[int, float]], in_run: dict[str, dict[int, float]]) -> dict[str, float]:
    """Per kind: the published run's rate over the calibrated one at the S the run measured (their
    geometric mean over its S)."""
    out = {}
    for name, row in in_run.items():
        plain = name.split("@")[0]
        curve = calibrated.get(plain) or calibrated.get(_base(plain))
        if curve:
            ratios = [r / _along(curve, s, {}) for s, r in row.items()]
            out[name] = float(np.exp(np.mean(np.log(ratios))))
    return out


_CACHE_DIR: Path | None = None  # the process's --cache-dir, where the command line was given one


def use_cache(cache_dir: str | Path | None) -> None:
    """Read this process's rates from ``cache_dir`` (a run's ``--cache-dir``): the dry-run, the block
    sizes and the ETA then use the calibration stored there, not the default folder's."""
    global _CACHE_DIR
    _CACHE_DIR = Path(cache_dir) if cache_dir is not None else None


def current(cache_dir: str | None = None) -> Rates:
    """:func:`load` from ``cache_dir``, else the folder :func:`use_cache` set, else the default; once
    per process and folder."""
    folder = cache_dir if cache_dir is not None else _CACHE_DIR
    return _loaded(Path(folder) if folder is not None else None)


@lru_cache(maxsize=4)
def _loaded(folder: Path | None) -> Rates:
    return load(folder)
