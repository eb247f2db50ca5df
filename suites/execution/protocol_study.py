"""``python -m suites demos-study``: which way of collecting the demonstrations gives the NIW tables the
paper printed (its Tables 2-4, ``Task.paper_niw``), for each task.

For every demonstration protocol (:mod:`suites.execution.demos`; the greedy expert also with
epsilon 0.2) at the task's number of pairs and at 9 times it (the authors' folder held 18,383 pairs
for CartPole, about 9 x 2,000), demonstrations as a run collects them (the task's expert and source
physics) are collected from ``seeds`` demonstration seeds (seed 0 is ``DEMO_SEED``, the set a run
uses) and NIW (eq. 13, with its 1/u) computed over the paper's grid.

One distance per (task, protocol): for each feature, both rows are scaled to sum to 1 and compared
by their total variation distance (half the L1 norm: 0 the same shape, 1 no overlap), then averaged
over the task's features. Shapes, not values: the paper's numbers exceed eq. 13's bound (docs/choices.md),
so they cannot be compared at face value, and a common factor does not move the chosen thresholds.
A row of zeros (no sample leaves the Small concept) counts as flat. ``agree`` counts the features
whose NIW argmax, the threshold a run picks, is the paper's.

The result goes to ``results/published/demo-protocols/`` (``niw.csv``, one row per threshold, and
``study.json``: the command, commit and machine); docs/choices.md shows it (a generated block).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from rlbnk.abstraction import niw_search
from suites.definition.registry import load_tasks
from suites.execution.artifacts import DEMO_SEED, _features, collect_demos, demo_expectation
from suites.locations import PUBLISHED
from suites.store.runs import atomic_write_bytes


def paper_tasks() -> tuple[str, ...]:
    """The study's default tasks: those whose NIW table the paper printed (``paper_niw``), variants left out."""
    return tuple(name for name, task in load_tasks().items() if task.paper_niw and not task.variant_of)


# (protocol, expert epsilon); each at the task's pairs and at PAIRS_FACTOR times them
PROTOCOLS = (("greedy", 0.0), ("greedy", 0.2), ("sampled", 0.0), ("short", 0.0), ("training", 0.0))
PAIRS_FACTOR = 9
OUT = PUBLISHED / "demo-protocols"


def niw_rows(task, protocol: str, epsilon: float, n_pairs: int, seed: int = DEMO_SEED) -> list[dict]:
    """One row per (feature, threshold) of the NIW table of these demonstrations, beside the paper's."""
    expect = demo_expectation(task, task.physics, task.expert, n_pairs, epsilon, protocol)
    demos = collect_demos(task, task.physics, n_pairs, task.expert, epsilon, seed, protocol, expect)
    table = niw_search(_features(task, demos.obs), task.physical_rank(demos.actions), task.niw_grid,
                       list(task.features), task.n_actions)
    rows = []
    for row in table.rows:
        paper = task.paper_niw.get(row.feature) or [np.nan] * len(row.deltas)
        for k, (delta, score) in enumerate(zip(row.deltas, row.scores)):
            rows.append({"task": task.name, "protocol": protocol, "epsilon": epsilon, "pairs": n_pairs, "seed": seed,
                         "feature": row.feature, "delta": delta, "niw": score, "paper_niw": paper[k],
                         "chosen": k == row.best_index, "paper_chosen": k == int(np.argmax(paper))})
    return rows


def _shape(values: np.ndarray) -> np.ndarray:
    total = values.sum()
    return values / total if total > 0 else np.full(len(values), 1.0 / len(values))


def distances(frame: pd.DataFrame) -> pd.DataFrame:
    """Per (task, protocol, epsilon, pairs, seed): the mean total variation distance between the
    feature rows' shapes and the paper's, and how many features pick the paper's threshold."""
    out = []
    for key, rows in frame.groupby(["task", "protocol", "epsilon", "pairs", "seed"], sort=False):
        tv, agree = [], 0
        for _, f in rows.groupby("feature", sort=False):
            tv.append(0.5 * np.abs(_shape(f["niw"].to_numpy()) - _shape(f["paper_niw"].to_numpy())).sum())
            agree += int(f["chosen"].to_numpy().argmax() == f["paper_chosen"].to_numpy().argmax())
        out.append(dict(zip(["task", "protocol", "epsilon", "pairs", "seed"], key), distance=float(np.mean(tv)),
                        agree=agree, features=len(tv)))
    return pd.DataFrame(out)


def summary(frame: pd.DataFrame) -> pd.DataFrame:
    """:func:`distances` over the seeds: mean and standard deviation of the distance, the seed-0 (a
    run's) agreement, and its chosen thresholds."""
    d = distances(frame)
    keys = ["task", "protocol", "epsilon", "pairs"]
    out = d.groupby(keys, sort=False).agg(distance=("distance", "mean"), sd=("distance", "std"),
                                          seeds=("seed", "nunique"), agree=("agree", "mean"),
                                          features=("features", "first")).reset_index()
    return out


def run_study(tasks=None, seeds: int = 5, log=print) -> pd.DataFrame:
    """The study's rows for ``tasks`` (default: :func:`paper_tasks`)."""
    loaded = load_tasks()
    rows = []
    for name in tasks or paper_tasks():
        task = loaded[name]
        for protocol, epsilon in PROTOCOLS:
            if protocol == "sampled" and task.expert == "controller":
                log(f"  {name}: sampled: the {task.expert} expert is deterministic (the same pairs as greedy), skipped")
                continue
            for n_pairs in (task.demo_pairs, PAIRS_FACTOR * task.demo_pairs):
                began = time.perf_counter()
                for seed in range(DEMO_SEED, DEMO_SEED + seeds):
                    rows += niw_rows(task, protocol, epsilon, n_pairs, seed)
                log(f"  {name}: {protocol}" + (f" epsilon {epsilon}" if epsilon else "")
                    + f", {n_pairs} pairs, {seeds} seeds ({time.perf_counter() - began:.0f} s)")
    return pd.DataFrame(rows)


def write_study(frame: pd.DataFrame, out: Path, command: list[str]) -> Path:
    from suites.execution.provenance import cpu_identity, git_info, identity_key

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "niw.csv", frame.to_csv(index=False, float_format="%.6g").encode())
    meta = {"command": command, "git": git_info(), "cpu": identity_key(cpu_identity()),
            "at": time.strftime("%Y-%m-%d %H:%M")}
    atomic_write_bytes(out / "study.json", (json.dumps(meta, indent=1, sort_keys=True) + "\n").encode())
    return out
