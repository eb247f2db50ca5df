"""The runner on an existing Ray cluster: a local `ray start --head`, stopped by PID afterwards."""

import os
import socket
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import pytest
from processes import kill_session

ROOT = Path(__file__).resolve().parent.parent
RAY = Path(sys.executable).parent / "ray"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def cluster():
    port = free_port()
    temp_dir = tempfile.mkdtemp(prefix="ray")  # short: Ray's unix sockets live under it (path limit ~107)
    env = {**os.environ, "RAY_AUTH_MODE": "disabled"}
    head = subprocess.Popen(
        [str(RAY), "start", "--head", "--block", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=1",
         "--include-dashboard=false", f"--temp-dir={temp_dir}"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        else:
            pytest.fail("the Ray head did not start")
        time.sleep(2)
        yield f"127.0.0.1:{port}"
    finally:
        kill_session(head)  # every process of the head's session, by PID
        shutil.rmtree(temp_dir, ignore_errors=True)


@pytest.mark.slow
def test_run_on_an_existing_cluster(cluster, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-m", "suites", "run", "normal", "--smoke", "--address", cluster,
                          "--out", str(tmp_path / "run"), "--no-report"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "on 1 CPUs" in out.stdout  # the cluster's resources, not this machine's
    records = pd.read_parquet(tmp_path / "run" / "records.parquet")
    assert records["method"].nunique() == 8 and records["setting"].nunique() == 3
