"""The run's ``manifest.json``: what ran, on what, and what became of it.

A :class:`Manifest` is begun for a new run (or resumed from an interrupted one), updated as the
run goes (the Ray session, the trial specs, resumes, retries) and finished (status, failed trials,
wall time, hashes). Every update is written at once (atomically), so a crash leaves a manifest
that says how far the run got.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from suites.execution import provenance
from suites.store import runs
from suites.store.demos import load as load_demos


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


class Manifest:
    def __init__(self, run_dir: Path, data: dict):
        self.run_dir, self.data = run_dir, data
        self._started = time.time()

    @classmethod
    def begin(cls, run_dir: Path, plan) -> "Manifest":
        run_dir.mkdir(parents=True, exist_ok=True)
        return cls(run_dir, {
            "run_format": runs.RUN_FORMAT,
            "plan": plan.key(),
            "suite": plan.suite.to_dict(),
            "smoke": plan.smoke,
            "seeds": list(plan.seeds),
            "command": sys.argv,
            "started": _now(),
            **provenance.environment_info(),
        })

    @classmethod
    def resume(cls, run_dir: Path, plan, error: type) -> "Manifest":
        """The manifest of an interrupted run of the same plan (``error`` when it is another plan's)."""
        data = runs.read_manifest(run_dir)
        if data.get("plan") != plan.key():
            raise error(f"--resume {run_dir}: that run was made with {data.get('plan')}, not {plan.key()}")
        return cls(run_dir, data)

    @property
    def resumes(self) -> int:
        return len(self.data.get("resumes", []))

    def save(self) -> None:
        runs.write_manifest(self.run_dir, self.data)

    def running(self, ray_session: dict) -> None:
        self.data["status"] = "running"
        self.data.setdefault("ray_sessions", []).append(ray_session)
        self.save()

    def planned(self, plan, specs: list[dict], cache: Path) -> None:
        """Every trial's config (one per seed, with the block it runs in) and the shared artifacts,
        before any trial runs; trials kept from an earlier attempt keep their entries."""
        self.data["cache_dir"] = str(cache)
        block_of = {tid: spec for spec in specs for tid in spec["members"].values()}
        trials = self.data.get("trials") or {}
        for t in plan.trials:
            spec = block_of.get(t.id)
            if spec is None and t.id in trials:
                continue
            entry = {"method": spec["method"], "setting": spec["setting"], "seed": t.seed,
                     "episodes": spec["episodes"], "params": spec["params"],
                     "knowledge": Path(k).name if (k := runs.artifact_path(spec, t.seed, "knowledge")) else None,
                     "block": spec["trial_id"]} if spec else {"method": t.method.name, "seed": t.seed}
            trials[t.id] = entry
        self.data["trials"] = trials
        self.data["artifacts"] = sorted(p.name for p in (self.run_dir / "artifacts").iterdir())
        self.save()

    def resumed(self, kept: set[str], rerun: list[str]) -> None:
        """One resume: when, what it kept and reran, and the machine and commit this part ran on (a
        long run may go on elsewhere: its records are that machine's from here on)."""
        info = provenance.environment_info()
        machine = {k: info["machine"].get(k) for k in ("cpu_model", "cpu", "cpus")}
        self.data.setdefault("resumes", []).append(
            {"at": _now(), "kept": sorted(kept & set(self.data["trials"])), "rerun": rerun, "machine": machine,
             "git": info["git"]})
        self.save()

    def retried(self, entry: dict) -> None:
        """One retry of a trial (its id, the retry number, the cause), kept at once."""
        self.data.setdefault("retries", []).append(entry)
        self.save()

    def interrupted(self) -> None:
        """Stopped by the user (Ctrl-C): neither finished nor failed. The unfinished trials are not
        listed as failed; ``--resume`` runs them, and the time so far is added to the next attempt's."""
        done = runs.finished_trials(self.run_dir)
        self.data.update({
            "status": "interrupted",
            "interrupted": _now(),
            "unfinished_trials": sorted(t for t in self.data.get("trials", {}) if t not in done),
            "wall_time_s": round(time.time() - self._started, 1) + (self.data.get("wall_time_s") or 0.0),
        })
        self.data.pop("failed_trials", None)
        self.save()

    def finish(self, frame_rows: int) -> list[str]:
        """Status, failed trials, the time this attempt took (added to earlier attempts'), the
        demonstrations' hashes and each trial's worker; returns the failed trial ids."""
        done = runs.finished_trials(self.run_dir)
        failed = sorted(t for t in self.data["trials"] if t not in done)
        artifacts = self.run_dir / "artifacts"
        self.data.pop("unfinished_trials", None)  # an interrupted attempt's, now run
        self.data.update({
            "status": "finished" if not failed else "finished with failures",
            "failed_trials": failed,
            "finished": _now(),
            "wall_time_s": round(time.time() - self._started, 1) + (self.data.get("wall_time_s") or 0.0),
            "records": frame_rows,
            "demonstrations": {p.name: load_demos(p).meta["sha256"] for p in sorted(artifacts.glob("demos-*.npz"))},
        })
        for trial, entry in self.data["trials"].items():
            worker = runs.trial_info(self.run_dir, trial)
            if worker is not None:
                entry["worker"] = worker
        self.save()
        return failed
