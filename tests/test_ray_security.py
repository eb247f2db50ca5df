"""The local Ray as `run` starts it: clients without its token are refused, and no port leaves loopback.

A head process calls ``suites.execution.raysession.start`` (what the runner calls) and stays up; clients in
other processes connect to its GCS at 127.0.0.1. Every client keeps Ray on loopback
(``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``), so no test traffic goes to the machine's other addresses,
and runs with an empty home folder, so a token under ``~/.ray`` cannot stand in for the run's.
"""

import ipaddress
import json
import os
import secrets
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from processes import kill_session, session_pids

ROOT = Path(__file__).resolve().parent.parent

HEAD = textwrap.dedent("""
    import json, os, sys
    from suites.execution import raysession
    info = raysession.start(num_cpus=1)
    import ray
    print(json.dumps({"gcs": ray.get_runtime_context().gcs_address,
                      "token_path": os.environ["RAY_AUTH_TOKEN_PATH"], **info}), flush=True)
    sys.stdin.read()  # up until the test closes stdin
""")

CLIENT = textwrap.dedent("""
    import sys, ray
    try:
        ray.init(address=sys.argv[1], log_to_driver=False, include_dashboard=False)
        print("ACCEPTED", ray.get(ray.remote(lambda: 42).remote(), timeout=60))
    except Exception as exc:
        print("REFUSED", type(exc).__name__, str(exc).splitlines()[0])
""")


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(PYTHONPATH=str(ROOT), HOME=str(tmp_path_factory.mktemp("home")))
    proc = subprocess.Popen([sys.executable, "-c", HEAD], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, start_new_session=True)
    try:
        line = proc.stdout.readline()
        assert line, "the head did not start"
        yield {**json.loads(line), "pid": proc.pid}
    finally:
        kill_session(proc)


def client(head, tmp_path, **env_vars) -> str:
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(HOME=str(tmp_path), RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", **env_vars)
    out = subprocess.run([sys.executable, "-c", CLIENT, head["gcs"]], env=env, capture_output=True, text=True,
                         timeout=120)
    verdict = [ln for ln in out.stdout.splitlines() if ln.startswith(("ACCEPTED", "REFUSED"))]
    assert verdict, out.stdout + out.stderr
    print(verdict[-1])  # shown with pytest -s: the refusal, in Ray's words
    return verdict[-1]


@pytest.mark.slow
def test_the_local_head_uses_a_fresh_private_token(head):
    assert head["gcs"].startswith("127.0.0.1:")
    assert head["token_auth"] is True and head["RAY_AUTH_MODE"] == "token"
    token = Path(head["token_path"])
    assert token.stat().st_mode & 0o777 == 0o600 and token.parent.stat().st_mode & 0o777 == 0o700
    assert len(token.read_text()) == 64


@pytest.mark.slow
def test_a_client_without_the_token_is_refused(head, tmp_path):
    no_token = client(head, tmp_path, RAY_AUTH_MODE="disabled")  # sends no token at all
    assert no_token.startswith("REFUSED AuthenticationError") and "missing or incorrect" in no_token
    wrong = client(head, tmp_path, RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(32))
    assert wrong.startswith("REFUSED AuthenticationError") and "missing or incorrect" in wrong
    # the same client with the run's token gets in: the refusals above are the token's doing
    assert client(head, tmp_path, RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=head["token_path"]) == "ACCEPTED 42"


def listening_sockets() -> dict[int, list[tuple[str, int]]]:
    """{socket inode: [(local address, port)]} of every listening TCP socket, from /proc/net/tcp{,6}."""
    out: dict[int, list] = {}
    for name, width in (("tcp", 8), ("tcp6", 32)):
        for line in Path(f"/proc/net/{name}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] != "0A":  # LISTEN
                continue
            hexaddr, hexport = fields[1].split(":")
            raw = bytes.fromhex(hexaddr)
            # the kernel prints each 32-bit word in host (little-endian) order
            packed = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
            out.setdefault(int(fields[9]), []).append((str(ipaddress.ip_address(packed)), int(hexport, 16)))
    return out


def socket_inodes(pid: int) -> set[int]:
    inodes = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(int(target[8:-1]))
    except OSError:
        pass
    return inodes


def is_loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address)
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip.is_loopback


@pytest.mark.slow
def test_no_ray_port_listens_beyond_loopback(head):
    listening = listening_sockets()
    ours = []
    for pid in session_pids(head["pid"]):  # the head's driver, GCS, raylet, agents and workers
        for inode in socket_inodes(pid):
            ours += [(pid, addr, port) for addr, port in listening.get(inode, [])]
    gcs_port = int(head["gcs"].rsplit(":", 1)[1])
    assert any(port == gcs_port for _, _, port in ours), ours  # the table was read: the GCS is in it
    assert len({pid for pid, _, _ in ours}) >= 3, ours  # driver, GCS, raylet at least
    exposed = [(pid, addr, port) for pid, addr, port in ours if not is_loopback(addr)]
    assert not exposed, f"listening beyond loopback: {exposed}"
