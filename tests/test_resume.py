"""Real runs killed with SIGKILL end with the records of an uninterrupted run: a killed driver by
``--resume``, a killed trial worker by the retry (one progress line, the cause in the manifest); a
run stopped by Ctrl-C says so in one line and resumes the same way."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from processes import kill_session, output_of, session_pids
from suites.store import runs as results

pytestmark = pytest.mark.xdist_group("resume")  # one worker runs the uninterrupted run for all three

ROOT = Path(__file__).resolve().parent.parent
SUITE = str(Path(__file__).resolve().parent / "data" / "e2e.toml")  # a method of each kind, 8 trials
TRIALS = 8
ARGS = ["run", SUITE, "--smoke", "--seeds", "2", "--episodes", "15", "--num-cpus", "2", "--no-report"]


def start(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # own session: killing the group also kills the Ray processes the driver started
    return subprocess.Popen([sys.executable, "-m", "suites", *args], cwd=ROOT, env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def records(run_dir):
    frame = pd.read_parquet(run_dir / "records.parquet")
    keep = [c for c in results.COLUMNS if c not in results.WALL_TIME_COLUMNS]
    return frame[keep].sort_values(["setting", "method", "seed", "phase", "episode"]).reset_index(drop=True)


@pytest.fixture(scope="session")  # not module: the slow tests run first, other modules' between these
def uninterrupted(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("full") / "run"
    full = start(*ARGS, "--out", str(run_dir))
    try:
        assert full.wait(timeout=600) == 0, full.stdout.read()
    finally:
        kill_session(full)
    return run_dir


@pytest.mark.slow
def test_sigkill_then_resume_equals_an_uninterrupted_run(uninterrupted, tmp_path):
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
    out = output_of(resumed, timeout=600)
    assert resumed.returncode == 0, out
    assert f"{len(kept)} finished trials kept" in out

    manifest = json.loads((broken_dir / "manifest.json").read_text())
    resume = manifest["resumes"][-1]
    assert sorted(resume["kept"]) == sorted(Path(k).stem for k in kept)
    assert resume["rerun"] and not set(resume["rerun"]) & set(resume["kept"])
    assert resume["machine"]["cpu"] == manifest["machine"]["cpu"] and resume["machine"]["cpus"] >= 1
    assert "commit" in resume["git"]  # the part after a resume names its machine and code
    assert manifest["status"] == "finished"
    for name, mtime in kept.items():  # finished trials were not run again
        assert (broken_dir / "trials" / name).stat().st_mtime_ns == mtime
    pd.testing.assert_frame_equal(records(broken_dir), records(uninterrupted))
    assert not list((broken_dir / "trials").glob("*.tmp"))


@pytest.mark.slow
def test_ctrl_c_is_an_interruption_and_resume_goes_on(uninterrupted, tmp_path):
    """SIGINT to the run's process group, as a terminal's Ctrl-C sends it: one line, exit 130, the
    manifest says interrupted (no failed trials), and --resume ends with an uninterrupted run's records."""
    run_dir = tmp_path / "stopped"
    # on one CPU the blocks run one after another, so at the first seed's records most of the run is
    # still to come (on two, the short blocks behind the first could all end before the signal did)
    one_cpu = [*ARGS[:ARGS.index("--num-cpus")], "--num-cpus", "1", "--no-report"]
    proc = start(*one_cpu, "--out", str(run_dir))
    try:
        deadline = time.time() + 300
        while time.time() < deadline and not list((run_dir / "trials").glob("*.parquet")):
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
    finally:
        kill_session(proc)
    assert proc.returncode == 130, out
    last = out.splitlines()[-1]
    match = re.fullmatch(rf"interrupted: (\d+) of {TRIALS} trials finished; resume with python -m suites run "
                         rf"{re.escape(SUITE)} --resume (.+)", last)
    assert match and match.group(2) == str(run_dir), out
    assert "Traceback" not in out and "failed" not in out and "KeyboardInterrupt" not in out, out
    finished = sorted(p.stem for p in (run_dir / "trials").glob("*.parquet"))
    assert TRIALS > int(match.group(1)) == len(finished) >= 1
    assert not list((run_dir / "trials").glob("*.error"))
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and "failed_trials" not in manifest
    assert len(manifest["unfinished_trials"]) == TRIALS - len(finished)

    resumed = start(*ARGS[:2], "--resume", str(run_dir), "--num-cpus", "2", "--no-report")
    out = output_of(resumed, timeout=600)
    assert resumed.returncode == 0, out
    assert f"{len(finished)} finished trials kept" in out
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["status"] == "finished" and manifest["failed_trials"] == []
    assert "unfinished_trials" not in manifest
    pd.testing.assert_frame_equal(records(run_dir), records(uninterrupted))


def trial_worker(proc) -> int | None:
    """The pid of a Ray worker of ``proc``'s session that is running a trial now."""
    for pid in session_pids(proc.pid):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                if fh.read().startswith(b"ray::ImplicitFunc.train"):
                    return pid
        except OSError:
            pass
    return None


@pytest.mark.slow
def test_a_killed_trial_worker_is_retried_with_one_line(uninterrupted, tmp_path):
    run_dir = tmp_path / "killed"
    proc = start(*ARGS, "--out", str(run_dir))
    try:
        deadline, pid = time.time() + 300, None
        while pid is None and time.time() < deadline:
            pid = trial_worker(proc)
            time.sleep(0.02)
        assert pid is not None, "no trial worker appeared"
        os.kill(pid, signal.SIGKILL)
        out, _ = proc.communicate(timeout=600)
    finally:
        kill_session(proc)
    assert proc.returncode == 0, out
    died = [line for line in out.splitlines() if "worker died" in line]
    assert len(died) == 1 and f"pid {pid} killed or crashed" in died[0] and died[0].endswith("retry 1/1"), out
    assert "Traceback" not in out and "ActorDiedError" not in out and "(raylet)" not in out, out
    assert "A worker died" in (run_dir / "ray-messages.log").read_text()  # Ray's own words, kept
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert [(r["retry"], r["cause"]) for r in manifest["retries"]] == [(1, died[0].split(": ", 1)[1][:-11])]
    pd.testing.assert_frame_equal(records(run_dir), records(uninterrupted))


@pytest.mark.slow
def test_a_partly_published_run_goes_on_from_its_published_seeds_elsewhere(uninterrupted, tmp_path):
    """`publish --partial` of a stopped run carries its finished seeds into the repository; a fresh
    folder on another machine (`run --resume PUBLISHED --out NEW`) runs only the rest and ends with
    the uninterrupted run's records."""
    import shutil

    stopped = tmp_path / "stopped"
    shutil.copytree(uninterrupted, stopped)
    gone = sorted((stopped / "trials").glob("*.parquet"))[:3]
    for path in gone:
        path.unlink()
    (stopped / "records.parquet").unlink()
    manifest = json.loads((stopped / "manifest.json").read_text())
    manifest["status"] = "interrupted"
    (stopped / "manifest.json").write_text(json.dumps(manifest))

    published = tmp_path / "published"
    pub = start("publish", str(stopped), "--partial", "--to", str(published), "--no-pages")
    out = output_of(pub, timeout=600)
    assert pub.returncode == 0, out
    shown = json.loads((published / "manifest.json").read_text())
    assert shown["status"] == "partial" and shown["partial"]["finished_trials"] == TRIALS - len(gone)
    assert not (published / "trials").exists() and (published / "report" / "claims.csv").exists()
    assert not (stopped / "records.parquet").exists()  # the run's own folder is left as it was

    again = tmp_path / "again"
    resumed = start(*ARGS[:2], "--resume", str(published), "--out", str(again), "--num-cpus", "2", "--no-report")
    out = output_of(resumed, timeout=600)
    assert resumed.returncode == 0, out
    assert f"unpacked {TRIALS - len(gone)} finished trials" in out and f"{TRIALS - len(gone)} finished trials kept" in out
    manifest = json.loads((again / "manifest.json").read_text())
    assert sorted(manifest["resumes"][-1]["rerun"]) == sorted(p.stem for p in gone)
    assert manifest["status"] == "finished" and manifest["unpacked_from"] == "published"
    pd.testing.assert_frame_equal(records(again), records(uninterrupted))
