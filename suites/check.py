"""``python -m suites check [--update]``: the regression gate CI runs, on the 2-core CI machine.

The one command that uses both rooms: it runs (execution) every suite at its smoke budget
(``all --smoke``: every setting, method and wrapper still runs), then the gate suite, and has
:func:`suites.analysis.regression.judgement` compare that run with the committed reference.
``--update`` writes the reference from three runs of the gate instead (do it on purpose, after a
change that is meant to change results, and commit the file). A speed failure alone reruns the gate,
up to three runs in all (:mod:`suites.analysis.regression` says why).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from suites.analysis.regression import GATE_FILE, SPEED_RUNS, judge, judgement, only_speed_failed, write_reference
from suites.definition.registry import load_suite
from suites.execution.plan import plan
from suites.execution.runner import execute


def run_check(update: bool = False, num_cpus: int | None = None, smoke: bool = True, log=print) -> int:
    """Exit status: 0 the gate passes (or the reference was written), 1 it fails.

    ``smoke=False`` skips gate 1 where the caller has just run it another way (CI: the test suite's
    ``test_smoke_run_of_every_suite_end_to_end`` runs the same ``all --smoke``)."""
    with tempfile.TemporaryDirectory(prefix="suites-check-") as tmp:
        tmp = Path(tmp)
        if smoke:
            log("gate 1/2: every suite at its smoke budget")
            smoke_plan = plan(load_suite("all"), smoke=True)
            _, failed = execute(smoke_plan, tmp / "smoke", num_cpus=num_cpus, log=lambda line: None)
            if failed:
                log(f"FAIL smoke: {len(failed)} trial(s) failed: {', '.join(failed)}")
                return 1
            log(f"ok   smoke: {len(smoke_plan.trials)} trials of every suite ran")
        else:
            log("gate 1/2: skipped (--no-smoke: the caller ran `all --smoke` already)")
        gate = load_suite("gate", GATE_FILE)
        log(f"gate 2/2: {gate.description}")
        runs: list[Path] = []
        while True:
            run_dir, failed = execute(plan(gate), tmp / f"gate{len(runs) + 1}", num_cpus=num_cpus,
                                      log=lambda line: None, calibrate=True)
            if failed:
                log(f"FAIL gate run: {len(failed)} trial(s) failed: {', '.join(failed)}")
                return 1
            runs.append(run_dir)
            if update:
                if len(runs) < SPEED_RUNS:
                    continue
                return write_reference(runs, log)
            results = judgement(runs)
            if not only_speed_failed(results) or len(runs) >= SPEED_RUNS:
                break
            slow = ", ".join(f"{c.setting}/{c.method} {c.bound:.2f}" for c in results if not c.passed)
            log(f"     speed below the floor in the best of {len(runs)} run(s) ({slow}); running the gate again "
                f"({len(runs) + 1}/{SPEED_RUNS}): a slower code is slow in every run, a busy moment is not")
        return judge(results, log)
