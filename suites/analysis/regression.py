"""The regression gate's judgement: a run of the gate suite (``suites/config/gate.toml``: CartPole, a
few seeds, a small budget) compared with the committed reference ``suites/config/gate/gate.csv``,
per method:
   - non-inferiority of jump-start and final return: the gate fails when the one-sided 95% Welch
     upper bound of (new - reference) lies below -margin * |reference mean| (the method is
     confidently worse by more than the margin; seed noise alone does not fail it);
   - a throughput floor on *relative speed*: each block's env steps/s (all its seeds' steps over its
     wall time, less the time its greedy evaluation checkpoints took) divided by the rate of a fixed
     calibration workload (``suites.execution.speed_unit``) timed in the same worker just before
     and after it. The median relative speed must stay above ``floor`` x the reference's. A machine
     that is slower or busy slows the calibration alike, so mostly only the learner's own slowdown
     fails it; but a block lasts seconds, and for one code one method's ratio to the reference came
     out between 0.49 (a CI run) and 1.84 (an idle machine of the reference's type). So a speed
     failure alone reruns the gate (up to ``SPEED_RUNS`` runs, the best judged: a slower code is
     slow in every run, a busy moment is not), and the reference's speeds are each seed's median of
     ``SPEED_RUNS`` runs. Speed is judged only on the reference's CPU identity: another CPU runs
     the learners and the workload at other ratios (a Zen 4 ran PPO's relative speed at 1.8x an
     Intel Xeon's, DQfD's at 2.4x), so there the floor is reported as not checked.

``python -m suites check`` (:mod:`suites.check`) runs the suites, :func:`judgement` compares and
:func:`judge` prints the verdict.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from suites.analysis.metrics import per_seed_metrics
from suites.definition.registry import CONFIG_DIR, load_suite, load_tasks
from suites.locations import GATE_REFERENCE_DIR
from suites.store.machines import identity_key, run_identity
from suites.store.phases import checkpoint_rows, training_rows
from suites.store.runs import read_manifest, read_records, trial_id, trial_info

GATE_FILE = CONFIG_DIR / "gate.toml"
REFERENCE_DIR = GATE_REFERENCE_DIR  # package data: an installed copy gates against it too
METRICS = ("jump_start", "final")
MARGIN = 0.10  # non-inferiority margin, relative to the reference mean
THROUGHPUT_FLOOR = 0.5  # new median relative speed must be >= this share of the reference's
SPEED_RUNS = 3  # gate runs behind a speed verdict at most, and behind the reference
ALPHA = 0.05


@dataclass(frozen=True)
class Comparison:
    setting: str
    method: str
    metric: str
    reference: float
    new: float
    bound: float  # one-sided upper bound of new - reference (metrics) or the new/ref ratio (throughput)
    limit: float
    passed: bool
    other_cpu: str = ""  # the reference's CPU identity, where it is not this machine's (speed not judged)

    def line(self) -> str:
        verdict = "ok  " if self.passed else "FAIL"
        if self.metric == "relative_speed" and self.other_cpu:
            return (f"skip {self.setting}/{self.method} {self.metric}: {self.new:,.0f} env steps per calibration unit; "
                    f"not judged, the reference ran on another CPU ({self.other_cpu}; `check --update` on this "
                    "machine type makes one)")
        if self.metric == "relative_speed":
            return (f"{verdict} {self.setting}/{self.method} {self.metric}: {self.new:,.0f} vs reference "
                    f"{self.reference:,.0f} env steps per calibration unit (ratio {self.bound:.2f}, "
                    f"floor {self.limit:.2f})")
        return (f"{verdict} {self.setting}/{self.method} {self.metric}: {self.new:.1f} vs reference {self.reference:.1f} "
                f"(95% upper bound of the difference {self.bound:+.1f}, must be >= {self.limit:+.1f})")


def welch_upper_bound(new: np.ndarray, ref: np.ndarray, alpha: float = ALPHA) -> float:
    """One-sided (1 - alpha) upper confidence bound of mean(new) - mean(ref), Welch's df."""
    diff = float(new.mean() - ref.mean())
    va = new.var(ddof=1) / len(new) if len(new) > 1 else 0.0
    vb = ref.var(ddof=1) / len(ref) if len(ref) > 1 else 0.0
    se = math.sqrt(va + vb)
    if se == 0.0:
        return diff
    df = (va + vb) ** 2 / ((va ** 2 / (len(new) - 1) if va else 0.0) + (vb ** 2 / (len(ref) - 1) if vb else 0.0))
    return diff + float(stats.t.ppf(1 - alpha, df)) * se


def compare(new: pd.DataFrame, ref: pd.DataFrame, margin: float = MARGIN, floor: float = THROUGHPUT_FLOOR,
            other_cpu: str = "") -> list[Comparison]:
    """Per (setting, method): non-inferiority of each metric and the throughput floor (not judged when
    ``other_cpu`` names the reference's CPU identity: it is not this machine's)."""
    out = []
    for (setting, method), r in ref.groupby(["setting", "method"], sort=True):
        n = new[(new["setting"] == setting) & (new["method"] == method)]
        if n.empty:
            out.append(Comparison(setting, method, "present", 1.0, 0.0, 0.0, 1.0, False))
            continue
        for metric in METRICS:
            a, b = n[metric].to_numpy(float), r[metric].to_numpy(float)
            limit = -margin * abs(float(b.mean()))
            bound = welch_upper_bound(a, b)
            out.append(Comparison(setting, method, metric, float(b.mean()), float(a.mean()), bound, limit,
                                  bound >= limit))
        # one median over seeds per gate run; the best run is judged (see the module's docstring)
        speed = float(n.groupby("run")["relative_speed"].median().max() if "run" in n else n["relative_speed"].median())
        ratio = speed / float(r["relative_speed"].median())
        out.append(Comparison(setting, method, "relative_speed", float(r["relative_speed"].median()),
                              speed, ratio, floor, ratio >= floor or bool(other_cpu), other_cpu))
    return out


def calibration_rate(info: dict | None) -> float:
    """The mean of the calibration rates timed before and after a trial (NaN when not timed)."""
    rates = [info[k] for k in ("calibration_before", "calibration_after") if info and k in info]
    return float(np.mean(rates)) if rates else math.nan


def checkpoint_seconds(records: pd.DataFrame, setting: str, block_of: dict, block_wall: dict) -> dict:
    """Per block: the seconds its greedy checkpoints took before its last training episode ended.

    A checkpoint runs while the whole block waits, from the training row it follows to its own rows'
    ``wall_time``; the speed floor is about learning, so those seconds leave the block's clock."""
    train = training_rows(records, setting).set_index(["method", "seed", "episode"])["wall_time"]
    out: dict = {}
    for (method, seed, after), rows in checkpoint_rows(records, setting).groupby(["method", "seed", "after_episode"]):
        block = block_of.get((method, seed))
        end, start = float(rows["wall_time"].max()), float(train.get((method, seed, after), float("nan")))
        if block is not None and end <= block_wall[block] and end >= start:
            out[block] = out.get(block, 0.0) + end - start
    return out


def gate_metrics(run_dir: Path) -> pd.DataFrame:
    records = read_records(run_dir)
    tasks = load_tasks()
    suite = load_suite("gate", GATE_FILE)
    frames = []
    for setting in suite.settings:
        per_seed = per_seed_metrics(training_rows(records, setting.name), tasks[setting.task].solved_return)
        per_seed.insert(0, "setting", setting.name)
        infos = [trial_info(run_dir, trial_id(setting.name, m, s)) for m, s in zip(per_seed["method"], per_seed["seed"])]
        per_seed["calibration"] = [calibration_rate(info) for info in infos]
        # seeds of one block share one clock: the block's speed is all its steps over its wall time
        per_seed["block"] = [(info or {}).get("block", f"{m}/{s}") for info, m, s in
                             zip(infos, per_seed["method"], per_seed["seed"])]
        wall = per_seed["env_steps"] / per_seed["steps_per_s"]
        block_wall = wall.groupby(per_seed["block"]).transform("max")
        evaluating = checkpoint_seconds(records, setting.name, dict(zip(zip(per_seed["method"], per_seed["seed"]),
                                                                        per_seed["block"])), block_wall.groupby(
            per_seed["block"]).max().to_dict())
        learning = block_wall - per_seed["block"].map(evaluating).fillna(0.0)
        block_rate = per_seed["env_steps"].groupby(per_seed["block"]).transform("sum") / learning
        per_seed["steps_per_s"] = block_rate
        per_seed["relative_speed"] = block_rate / per_seed["calibration"]
        frames.append(per_seed[["setting", "method", "seed", "jump_start", "final", "steps_per_s", "calibration",
                                "relative_speed"]])
    return pd.concat(frames, ignore_index=True)


def gate_runs(run_dirs: list[Path]) -> pd.DataFrame:
    """The metrics of one or more runs of the gate, one ``run`` column. The returns are the same in
    every run (a trial's seed fixes them); only the speed columns differ."""
    return pd.concat([gate_metrics(d).assign(run=i) for i, d in enumerate(run_dirs)], ignore_index=True)


def reference_of(runs: pd.DataFrame) -> pd.DataFrame:
    """The reference rows: the first run's, with each seed's speed columns the median over the runs."""
    keys = ["setting", "method", "seed"]
    first = runs[runs["run"] == runs["run"].min()].drop(columns="run")
    speeds = runs.groupby(keys, sort=False)[["steps_per_s", "calibration", "relative_speed"]].median()
    return first.drop(columns=list(speeds.columns)).merge(speeds.reset_index(), on=keys)[first.columns]


def write_reference(run_dirs: list[Path], log=print) -> int:
    """Make the committed reference from ``run_dirs`` (``SPEED_RUNS`` runs of the gate, see above)."""
    new = reference_of(gate_runs(run_dirs))
    manifest = read_manifest(run_dirs[0])
    REFERENCE_DIR.mkdir(parents=True, exist_ok=True)
    ref_file = REFERENCE_DIR / "gate.csv"
    new.to_csv(ref_file, index=False, float_format="%.6g")
    (REFERENCE_DIR / "gate.json").write_text(json.dumps(
        {"git": manifest.get("git"), "machine": manifest.get("machine"), "compute": manifest.get("compute"),
         "packages": manifest.get("packages"), "lock_sha256": manifest.get("environment", {}).get("lock_sha256"),
         "margin": MARGIN, "throughput_floor": THROUGHPUT_FLOOR, "speed_runs": len(run_dirs)},
        indent=1, sort_keys=True) + "\n")
    log(f"reference written: {ref_file} ({len(new)} rows, speeds the median of {len(run_dirs)} runs); commit it")
    return 0


def judgement(run_dirs: list[Path]) -> list[Comparison] | str:
    """The gate's checks on one or more runs of it, or why there are none (no or an unreadable reference)."""
    ref_file = REFERENCE_DIR / "gate.csv"
    if not ref_file.exists():
        return f"no reference at {ref_file}: run `python -m suites check --update` once and commit it"
    made_on = identity_key(run_identity(json.loads((REFERENCE_DIR / "gate.json").read_text())))
    here = identity_key(run_identity(read_manifest(run_dirs[0])))
    try:
        return compare(gate_runs(run_dirs), pd.read_csv(ref_file), other_cpu="" if made_on == here else made_on)
    except (ValueError, KeyError) as exc:  # pandas' parser errors are ValueErrors; a missing column a KeyError
        return (f"the reference {ref_file} is unreadable ({type(exc).__name__}: {exc}); "
                "`python -m suites check --update` rewrites it")


def only_speed_failed(results: list[Comparison] | str) -> bool:
    """True when some check failed and every failed one is a speed floor (another run may decide it)."""
    if isinstance(results, str):
        return False
    failed = [c for c in results if not c.passed]
    return bool(failed) and all(c.metric == "relative_speed" for c in failed)


def judge(results: list[Comparison] | str, log=print) -> int:
    """Print the gate's checks (:func:`judgement`). Exit status: 0 the gate passes, 1 it fails."""
    if isinstance(results, str):
        log(f"FAIL {results}")
        return 1
    for c in results:
        log(c.line())
    failed = [c for c in results if not c.passed]
    log(f"gate {'FAILED' if failed else 'passed'}: {len(results) - len(failed)}/{len(results)} checks ok")
    return 1 if failed else 0
