"""The runner on an existing Ray cluster: a local `ray start --head` with token authentication, on
loopback only, stopped by PID afterwards. The driver gets the token the way a cluster user passes it
(``RAY_AUTH_TOKEN_PATH``); without it the run stops with one line."""

import os
import secrets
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
SUITE = str(ROOT / "tests" / "data" / "e2e.toml")  # a method of each kind; at one seed, 4 trials
RAY = Path(sys.executable).parent / "ray"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


pytestmark = pytest.mark.xdist_group("cluster")  # one worker starts the head for both tests


@pytest.fixture(scope="module")
def cluster():
    port = free_port()
    temp_dir = tempfile.mkdtemp(prefix="ray")  # short: Ray's unix sockets live under it (path limit ~107)
    token = Path(temp_dir) / "auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token), RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0")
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
        yield {"address": f"127.0.0.1:{port}", "token": str(token)}
    finally:
        kill_session(head)  # every process of the head's session, by PID
        shutil.rmtree(temp_dir, ignore_errors=True)


def run_on(cluster, tmp_path, **env_vars):
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(PYTHONPATH=str(ROOT), HOME=str(tmp_path), **env_vars)  # no ~/.ray token to fall back on
    return subprocess.run([sys.executable, "-m", "suites", "run", SUITE, "--smoke", "--seeds", "1", "--address",
                           cluster["address"], "--out", str(tmp_path / "run"), "--no-report"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_without_the_clusters_token_the_run_stops_with_one_line(cluster, tmp_path):
    out = run_on(cluster, tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "cannot connect to a Ray cluster (AuthenticationError" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_run_on_an_existing_cluster(cluster, tmp_path):
    out = run_on(cluster, tmp_path, RAY_AUTH_TOKEN_PATH=cluster["token"])
    assert out.returncode == 0, out.stdout + out.stderr
    assert "on 1 CPUs" in out.stdout  # the cluster's resources, not this machine's
    records = pd.read_parquet(tmp_path / "run" / "records.parquet")
    assert records["method"].nunique() == 4 and records["setting"].nunique() == 1


@pytest.mark.slow
def test_a_dry_run_on_a_cluster_schedules_on_its_cpus(cluster, tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(PYTHONPATH=str(ROOT), HOME=str(tmp_path), RAY_AUTH_TOKEN_PATH=cluster["token"])
    out = subprocess.run([sys.executable, "-m", "suites", "run", SUITE, "--seeds", "2", "--dry-run", "--address",
                          cluster["address"]], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "schedule on 1 CPUs" in out.stdout and out.stderr == ""  # the head's one CPU, asked; not this machine's


def test_a_dry_run_at_an_address_nobody_answers_says_so_in_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    out = subprocess.run([sys.executable, "-m", "suites", "run", SUITE, "--seeds", "2", "--dry-run", "--address",
                          f"127.0.0.1:{free_port()}"], cwd=tmp_path, env={**env, "PYTHONPATH": str(ROOT)},
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stderr.count("\n") == 1 and "cannot connect to a Ray cluster" in out.stderr
    assert f"the schedule below is for this machine's {os.cpu_count()} CPUs" in out.stderr
    assert f"schedule on {os.cpu_count()} CPUs" in out.stdout
