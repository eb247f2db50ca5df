"""A run's progress: one line per finished or retried block, a heartbeat every minute, and an ETA
from the blocks' estimated costs (:mod:`suites.execution.estimate.cost`), corrected as blocks finish."""

from __future__ import annotations

import re
import time
from pathlib import Path

def eta_seconds(cost: dict[str, float], took: dict[str, float], running: dict[str, float], now: float,
                slots: int) -> float:
    """Seconds left: blocks' estimated costs (:mod:`suites.execution.estimate.cost`) scaled by how long the
    finished blocks took against theirs, minus what the blocks in flight have run (``running``: their
    start times), spread over ``slots`` CPUs, and no less than the longest block in flight still needs.
    Finished blocks only would count the in-flight ones' work as not done (on 2 CPUs, ETAs of twice
    the truth after the first block)."""
    estimated = sum(cost[t] for t in took)
    speed = sum(took.values()) / estimated if estimated > 0 else 1.0
    in_flight = [max(cost[t] * speed - (now - start), 0.0) for t, start in running.items()]
    queued = sum(cost[t] * speed for t in cost if t not in took and t not in running)
    return max(max(in_flight, default=0.0), (sum(in_flight) + queued) / max(slots, 1))


class Progress:
    """Ray Tune callback printing one line per finished block, and every minute a heartbeat, with
    an ETA (:func:`eta_seconds`) that a fast or a slow machine corrects as blocks finish."""

    def __init__(self, specs: list[dict], log, retries: int, on_retry, slots: int = 1):
        from ray import tune

        class Callback(tune.Callback):
            def on_trial_start(cb, iteration, trials, trial, **info):
                self.running.setdefault(trial.config["spec"]["trial_id"], time.time())

            def on_trial_complete(cb, iteration, trials, trial, **info):
                self.finished(trial, error=False)

            def on_trial_error(cb, iteration, trials, trial, **info):
                self.finished(trial, error=True)

            def on_trial_recover(cb, iteration, trials, trial, **info):
                self.retried(trial)

            def on_step_begin(cb, iteration, trials, **info):
                self.heartbeat()

        self.callback = Callback()
        self.total, self.log, self.max_retries, self.on_retry = len(specs), log, retries, on_retry
        self.cost = {s["trial_id"]: max(s.get("estimate_s", 1.0), 1e-3) for s in specs}
        self.slots, self.running, self.took = slots, {}, {}  # start times in flight; finished blocks' seconds
        self.done = self.failed = 0
        self.retries: list[dict] = []  # which trial, which attempt, why
        self.start = self.last_line = time.time()

    def retried(self, trial) -> None:
        spec = trial.config["spec"]
        attempt = sum(r["trial"] == spec["trial_id"] for r in self.retries) + 1
        cause = failure_cause(trial.error_file)
        entry = {"trial": spec["trial_id"], "retry": attempt, "cause": cause, "at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        self.retries.append(entry)
        self.on_retry(entry)
        self.log(f"      trial {spec['trial_id']}: {cause}, retry {attempt}/{self.max_retries}")
        self.last_line = time.time()

    def finished(self, trial, error: bool) -> None:
        self.done += 1
        spec = trial.config["spec"]
        now = time.time()
        elapsed = now - self.start
        self.took[spec["trial_id"]] = now - self.running.pop(spec["trial_id"], self.start)
        if error:
            self.failed += 1
            first = next(iter(spec["members"].values()))
            what = f"FAILED (see trials/{first}.error" + (" and its block's others)" if len(spec["members"]) > 1 else ")")
        else:
            r = trial.last_result or {}
            what = (f"final return {r.get('final_return', float('nan')):7.1f} (mean of {len(spec['seeds'])}), "
                    f"{r.get('env_steps', 0):>10,} steps")
        self.log(f"[{self.done:>3}/{self.total}] {spec['trial_id']:<44} {what} | "
                 f"elapsed {clock(elapsed)}, ETA {clock(self.eta(now))}")
        self.last_line = now

    def eta(self, now: float) -> float:
        return eta_seconds(self.cost, self.took, self.running, now, self.slots)

    def heartbeat(self) -> None:
        now = time.time()
        if now - self.last_line > 60:
            self.log(f"      ... {self.done}/{self.total} blocks finished, elapsed {clock(now - self.start)}, "
                     f"ETA {clock(self.eta(now))}")
            self.last_line = now


def failure_cause(error_file: str | None) -> str:
    """One phrase for a failed attempt, from the error text Tune stored for it.

    Ray does not say which signal ended a worker; it gives the pid and an exit type.
    """
    try:
        text = Path(error_file).read_text() if error_file else ""
    except OSError:
        text = ""
    last = text.rsplit("Failure # ", 1)[-1]
    if "actor died unexpectedly" in last or "worker process has died" in last:
        pid = re.search(r"\bpid: (\d+)", last)
        exit_type = re.search(r"Worker exit type: (\w+)", last)
        return ("worker died (" + (f"pid {pid.group(1)} " if pid else "") + "killed or crashed"
                + (f", {exit_type.group(1)}" if exit_type else "") + ")")
    lines = [ln.strip() for ln in last.splitlines()[1:] if ln.strip()]
    return f"raised {lines[-1][:200]}" if lines else "failed"


def clock(seconds: float) -> str:
    seconds = int(seconds)
    return f"{seconds // 60}:{seconds % 60:02d}"
