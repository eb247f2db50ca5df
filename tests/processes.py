"""Helpers for tests that start real processes (Ray drivers, a Ray head): kill all they started."""

import os
import signal
import time


def session_pids(sid: int) -> list[int]:
    pids = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                if os.getsid(int(name)) == sid:
                    pids.append(int(name))
            except (ProcessLookupError, PermissionError):
                pass
    return pids


def kill_session(proc) -> None:
    """SIGKILL a process started with ``start_new_session=True`` and every process of its session
    (Ray's workers sit in process groups of their own, but in the same session), then reap it."""
    for _ in range(50):
        pids = session_pids(proc.pid)
        if not pids:
            break
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.1)
    proc.wait(timeout=30)


def output_of(proc, timeout: float) -> str:
    """The output of a run started with ``start_new_session=True``, once it ends; whatever happens,
    nothing it started outlives the test."""
    try:
        out, _ = proc.communicate(timeout=timeout)
    finally:
        kill_session(proc)
    return out
