"""A cluster without a shared file system: the records travel through Ray, the driver alone writes them.

A two-node Ray cluster on 127.0.0.1 with token authentication: the head (the driver's node, with no
CPUs, so no trial can run there) and a worker node (one CPU: every block runs on it) in a mount
namespace of its own, where the folder holding the driver's run folder and cache is covered by an
empty read-only file system: its processes can neither read nor write them, as on another machine
(checked from inside that namespace). A run with ``--address`` finishes with every record, and a
run whose driver is SIGKILLed resumes to the same records."""

import json
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest
from processes import kill_session, output_of

from suites.store import runs as results

ROOT = Path(__file__).resolve().parent.parent
RAY = Path(sys.executable).parent / "ray"
SUITE = """
seeds = 2
methods = ["rlbnk_switch", "ppo_finetune", "bc"]  # artifacts, a cached pre-training, policies of both kinds

[[settings]]
name = "cartpole"
task = "cartpole"
episodes = 12

[smoke]
seeds = 2
episodes = 12
params = { update_timestep = 200 }
"""
TRIALS = 6  # 3 methods x 2 seeds


def can_hide_folders() -> bool:
    """A private mount namespace (root on Linux), where the worker node's view of the disk differs."""
    if not shutil.which("unshare") or not shutil.which("nsenter") or os.geteuid() != 0:
        return False
    return subprocess.run(["unshare", "--mount", "true"], capture_output=True).returncode == 0


pytestmark = [pytest.mark.slow,
              pytest.mark.xdist_group("cluster_storage"),  # one worker starts the cluster and the full run for both
              pytest.mark.skipif(not can_hide_folders(), reason="needs a private mount namespace (root, unshare)")]


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ray_env(token: Path, home: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token), RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0",
               HOME=str(home))
    return env


def wait_for_port(port: int) -> None:
    import socket

    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            time.sleep(0.5)
    pytest.fail("the Ray head did not start")


def wait_for_cpus(address: str, token: Path, home: Path, cpus: int) -> None:
    """Until the worker node has joined (the cluster shows its CPU)."""
    probe = ("import ray, sys; ray.init(address=sys.argv[1], logging_level='ERROR', log_to_driver=False); "
             "print(int(ray.cluster_resources().get('CPU', 0)))")
    deadline = time.time() + 180
    while time.time() < deadline:
        out = subprocess.run([sys.executable, "-c", probe, address], env=ray_env(token, home), capture_output=True,
                             text=True, timeout=120)
        if out.returncode == 0 and out.stdout.strip().splitlines()[-1:] == [str(cpus)]:
            return
        time.sleep(2)
    pytest.fail(f"the worker node did not join: {out.stdout} {out.stderr}")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    hidden = tmp_path_factory.getbasetemp()  # every test's folders (run folders, caches) lie under it
    port = free_port()
    head_dir = Path(tempfile.mkdtemp(prefix="rayh"))  # short: Ray's unix sockets live under it (path limit ~107)
    node_dir = Path(tempfile.mkdtemp(prefix="rayw"))  # the worker node's own: its sessions, sockets, packages
    token = head_dir / "auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    address = f"127.0.0.1:{port}"
    head = subprocess.Popen(
        [str(RAY), "start", "--head", "--block", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=0",
         "--include-dashboard=false", f"--temp-dir={head_dir}"],
        env=ray_env(token, head_dir), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    node = None
    try:
        wait_for_port(port)
        join = f"{sys.executable} {ROOT / 'tests' / 'ray_node.py'} {address} 1 {node_dir}"  # tests/ray_node.py: why
        node = subprocess.Popen(
            ["unshare", "--mount", "--propagation", "private", "sh", "-c",
             f"mount -t tmpfs -o ro,size=64k suites-hidden {hidden} && exec {join}"],
            env=ray_env(token, node_dir), cwd=node_dir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True)
        wait_for_cpus(address, token, head_dir, 1)
        yield {"address": address, "token": str(token), "node": node, "hidden": hidden}
    finally:
        if node is not None:
            kill_session(node)
        kill_session(head)
        shutil.rmtree(head_dir, ignore_errors=True)
        shutil.rmtree(node_dir, ignore_errors=True)


def start(cluster, cwd: Path, *args):
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(PYTHONPATH=str(ROOT), HOME=str(cwd), RAY_AUTH_TOKEN_PATH=cluster["token"])
    return subprocess.Popen([sys.executable, "-m", "suites", "run", *args, "--address", cluster["address"],
                             "--no-report"], cwd=cwd, env=env, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def workplace(tmp_path: Path) -> Path:
    """The driver's folder: the suite file, the run folder and the cache lie under it."""
    (tmp_path / "mine.toml").write_text(textwrap.dedent(SUITE))
    return tmp_path


def assert_out_of_reach(cluster, folder: Path) -> None:
    """Inside the worker node's mount namespace ``folder`` does not exist, and nothing can be written
    where it would be, while this process sees it."""
    check = textwrap.dedent("""
        import os, sys
        folder, hidden = sys.argv[1], sys.argv[2]
        if os.path.exists(folder) or os.listdir(hidden):
            sys.exit("the folder is visible")
        try:
            open(os.path.join(hidden, "probe"), "w")
        except OSError:
            print("out of reach")
        else:
            sys.exit("writable")
    """)
    assert folder.is_dir()
    out = subprocess.run(["nsenter", f"--mount=/proc/{cluster['node'].pid}/ns/mnt", sys.executable, "-c", check,
                          str(folder), str(cluster["hidden"])], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "out of reach", out.stdout + out.stderr


def records(run_dir: Path) -> pd.DataFrame:
    frame = pd.read_parquet(run_dir / "records.parquet")
    keep = [c for c in results.COLUMNS if c not in results.WALL_TIME_COLUMNS]
    return frame[keep].sort_values(results.SORT_KEYS).reset_index(drop=True)


def assert_every_record(run_dir: Path) -> None:
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["status"] == "finished" and manifest["failed_trials"] == []
    trials = sorted(manifest["trials"])
    assert len(trials) == TRIALS
    assert sorted(p.stem for p in (run_dir / "trials").glob("*.parquet")) == trials
    assert sorted(p.stem for p in (run_dir / "policies").glob("*.npz")) == trials  # every method here has one
    frame = records(run_dir)
    for trial in trials:
        entry = manifest["trials"][trial]
        rows = frame[(frame["method"] == entry["method"]["name"]) & (frame["seed"] == entry["seed"])]
        assert len(rows[rows["phase"] == "train"]) == 12 or entry["method"]["name"] == "bc"
        assert entry["worker"]["pid"] > 0  # the worker info came back too
    assert not list(run_dir.rglob("*.tmp"))


@pytest.fixture(scope="module")
def finished(cluster, tmp_path_factory):
    where = workplace(tmp_path_factory.mktemp("full"))
    run = start(cluster, where, str(where / "mine.toml"), "--smoke", "--seeds-per-trial", "1", "--out",
                str(where / "run"))
    out = output_of(run, timeout=900)
    assert run.returncode == 0, out
    return where, out


def test_a_run_whose_workers_cannot_reach_its_folder_has_every_record(cluster, finished):
    where, out = finished
    assert "on 1 CPUs" in out  # the worker node's CPU: the head has none, so every block ran there
    assert_out_of_reach(cluster, where / "run")
    assert_out_of_reach(cluster, where / "results")  # the cache (its pre-training came back to the driver)
    assert list((where / "results" / "cache" / "pretrained").glob("ppo-*.npz"))
    assert_every_record(where / "run")


def test_a_killed_driver_resumes_on_the_cluster(cluster, finished, tmp_path):
    where = workplace(tmp_path)
    run_dir = where / "run"
    broken = start(cluster, where, str(where / "mine.toml"), "--smoke", "--seeds-per-trial", "1", "--out",
                   str(run_dir), "--cache-dir", str(where / "cache"))
    try:
        deadline = time.time() + 600
        while time.time() < deadline and not list((run_dir / "trials").glob("*.parquet")) and broken.poll() is None:
            time.sleep(0.05)
    finally:
        kill_session(broken)  # SIGKILL: the driver and what it started, not the cluster
    kept = {p.name: p.stat().st_mtime_ns for p in (run_dir / "trials").glob("*.parquet")}
    assert 1 <= len(kept) < TRIALS and not (run_dir / "records.parquet").exists()

    resumed = start(cluster, where, str(where / "mine.toml"), "--resume", str(run_dir), "--cache-dir",
                    str(where / "cache"))
    out = output_of(resumed, timeout=900)
    assert resumed.returncode == 0, out
    assert f"{len(kept)} finished trials kept" in out
    for name, mtime in kept.items():  # finished trials were not run again
        assert (run_dir / "trials" / name).stat().st_mtime_ns == mtime
    assert_out_of_reach(cluster, run_dir)
    assert_every_record(run_dir)
    pd.testing.assert_frame_equal(records(run_dir), records(finished[0] / "run"))
