"""A real run killed with SIGKILL, then resumed, ends with the records of an uninterrupted run."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from processes import kill_session
from suites import results

ROOT = Path(__file__).resolve().parent.parent
ARGS = ["run", "normal", "--smoke", "--seeds", "2", "--episodes", "40", "--num-cpus", "2", "--no-report"]


def start(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # own session: killing the group also kills the Ray processes the driver started
    return subprocess.Popen([sys.executable, "-m", "suites", *args], cwd=ROOT, env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def records(run_dir):
    frame = pd.read_parquet(run_dir / "records.parquet")
    keep = [c for c in results.COLUMNS if c not in results.WALL_TIME_COLUMNS]
    return frame[keep].sort_values(["setting", "method", "seed", "phase", "episode"]).reset_index(drop=True)


@pytest.mark.slow
def test_sigkill_then_resume_equals_an_uninterrupted_run(tmp_path):
    full = start(*ARGS, "--out", str(tmp_path / "full"))
    try:
        assert full.wait(timeout=600) == 0, full.stdout.read()
    finally:
        kill_session(full)

    broken_dir = tmp_path / "broken"
    broken = start(*ARGS, "--out", str(broken_dir))
    try:
        deadline = time.time() + 300
        while time.time() < deadline and len(list((broken_dir / "trials").glob("*.parquet"))) < 2:
            time.sleep(0.05)
    finally:
        kill_session(broken)
    kept = {p.name: p.stat().st_mtime_ns for p in (broken_dir / "trials").glob("*.parquet")}
    assert len(kept) >= 2
    assert not (broken_dir / "records.parquet").exists()  # the driver died before gathering

    # one CPU now: the records must not depend on how many trials ran side by side
    resumed = start(*ARGS[:2], "--resume", str(broken_dir), "--num-cpus", "1", "--no-report")
    try:
        out, _ = resumed.communicate(timeout=600)
    finally:
        kill_session(resumed)
    assert resumed.returncode == 0, out
    assert f"{len(kept)} finished trials kept" in out

    manifest = json.loads((broken_dir / "manifest.json").read_text())
    resume = manifest["resumes"][-1]
    assert sorted(resume["kept"]) == sorted(Path(k).stem for k in kept)
    assert resume["rerun"] and not set(resume["rerun"]) & set(resume["kept"])
    assert manifest["status"] == "finished"
    for name, mtime in kept.items():  # finished trials were not run again
        assert (broken_dir / "trials" / name).stat().st_mtime_ns == mtime
    pd.testing.assert_frame_equal(records(broken_dir), records(tmp_path / "full"))
    assert not list((broken_dir / "trials").glob("*.tmp"))
