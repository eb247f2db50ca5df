"""The Ray a run uses: a local head that only holders of its token on this machine can use, or a cluster.

A local head (no ``--address``) gets two protections, both on by default and neither optional:

- token authentication (``RAY_AUTH_MODE=token``). Unless the user points Ray at a token
  (``RAY_AUTH_TOKEN`` or ``RAY_AUTH_TOKEN_PATH``), each driver process writes a fresh random token
  to a private temp file (folder 0700, file 0600) that ``RAY_AUTH_TOKEN_PATH`` names, and deletes
  it when it exits: nothing is written under ``~/.ray``, and the token dies with the run.
- every port on 127.0.0.1: ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` makes Ray the single-machine Ray
  whose node address is the loopback, so its gRPC servers, agents and workers bind 127.0.0.1
  instead of every interface; ``_node_ip_address="127.0.0.1"`` alone does not do that.

Ray reads these variables when it is imported, so :func:`configure` sets them before the first
``import ray`` of the process and refuses to run a Ray that was imported before it could.
A cluster (``--address``) keeps Ray's own token lookup (``RAY_AUTH_TOKEN``, ``RAY_AUTH_TOKEN_PATH``,
``~/.ray/auth_token``): copy the token that ``ray get-auth-token`` prints on the head node there.
"""

from __future__ import annotations

import atexit
import io
import logging
import os
import secrets
import shutil
import socket
import sys
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

LOOPBACK = "127.0.0.1"
TOKEN_VARS = ("RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH")
QUIET_TUNE = {
    "TUNE_DISABLE_AUTO_CALLBACK_LOGGERS": "1",  # no tensorboard/csv files per trial
    "RAY_AIR_NEW_OUTPUT": "0",
    "TUNE_PRINT_ALL_TRIAL_ERRORS": "0",  # the runner prints one line per failure; tracebacks go to trials/
    "TUNE_DISABLE_SIGINT_HANDLER": "1",  # Ctrl-C reaches the runner as KeyboardInterrupt: an interruption,
    # where Tune's own handler would end the trials in flight as if they had failed
}


class RaySessionError(Exception):
    """Ray cannot be started or reached safely; the message is one line for the user."""


def _private_token_file() -> str:
    folder = tempfile.mkdtemp(prefix="suites-ray-token-")  # mode 0700
    path = Path(folder) / "auth_token"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(secrets.token_hex(32))  # the form `ray.init` itself writes: 64 hex characters
    atexit.register(shutil.rmtree, folder, True)
    return str(path)


def is_loopback(address: str | None) -> bool:
    """A local head, or a cluster address on this machine's loopback."""
    if not address:
        return True
    host = address.split("://", 1)[-1].rpartition(":")[0]
    return host in ("127.0.0.1", "localhost", "::1", "[::1]")


def configure(address: str | None = None) -> dict:
    """Set the environment Ray must see at import; returns the Ray variables in effect.

    Local head (``address`` None): token authentication and loopback only. A cluster's settings
    are the user's, but a driver reaching one at 127.0.0.1 stays on loopback too: otherwise Ray
    swaps 127.0.0.1 for the machine's network address before it connects.
    """
    local = address is None
    want: dict[str, str] = {}
    if local:
        if os.environ.get("RAY_AUTH_MODE", "token") != "token":
            raise RaySessionError(
                f"RAY_AUTH_MODE={os.environ['RAY_AUTH_MODE']} is set: the suite starts its local Ray only with "
                "token authentication; unset RAY_AUTH_MODE")
        want["RAY_AUTH_MODE"] = "token"
    if is_loopback(address):
        want["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    if "ray" in sys.modules:
        wrong = {k: v for k, v in want.items() if os.environ.get(k) != v}
        if wrong or (local and not any(os.environ.get(v) for v in TOKEN_VARS)):
            raise RaySessionError(
                "ray was imported before the suite could configure it (it reads its settings at import); "
                "run the suite in a fresh process, or set " + ", ".join(f"{k}={v}" for k, v in want.items())
                + " before importing ray")
        return _effective()
    os.environ.update(want)
    for key, value in QUIET_TUNE.items():
        os.environ.setdefault(key, value)
    if local and not any(os.environ.get(v) for v in TOKEN_VARS):
        os.environ["RAY_AUTH_TOKEN_PATH"] = _private_token_file()
    return _effective()


def _effective() -> dict:
    names = ("RAY_AUTH_MODE", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")
    out = {k: os.environ.get(k) for k in names}
    out["token"] = next((f"${v}" for v in TOKEN_VARS if os.environ.get(v)), "Ray's default lookup")
    return out


def probe(address: str, timeout: float = 5.0) -> None:
    """Fail fast when ``host:port`` (or ``ray://host:port``) accepts no TCP connection."""
    target = address.split("://", 1)[-1]
    host, sep, port = target.rpartition(":")
    if not sep or not port.isdigit():
        return  # "auto" or another form Ray resolves itself
    try:
        socket.create_connection((host or LOOPBACK, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise RaySessionError(f"--address {address}: cannot connect to a Ray cluster ({exc.strerror or exc})") from None


def start(num_cpus: int | None = None, address: str | None = None, runtime_env: dict | None = None) -> dict:
    """Start the local head (or connect to ``address``); returns what the manifest records of it."""
    settings = configure(address)
    if address:
        probe(address)  # ray.init itself retries an unreachable address for many minutes
    import ray
    from ray._private.authentication import authentication_utils

    quiet = {"log_to_driver": False, "logging_level": logging.ERROR, "include_dashboard": False}
    if address is None:
        if not authentication_utils.is_token_auth_enabled():
            raise RaySessionError(f"ray {ray.__version__} did not enable token authentication; "
                                  "install the locked Ray (pip install -c requirements.lock -e .)")
        ray.init(num_cpus=num_cpus or os.cpu_count(), _node_ip_address=LOOPBACK, **quiet)
    else:
        try:
            ray.init(address=address, runtime_env=runtime_env, **quiet)
        except Exception as exc:  # ConnectionError, AuthenticationError, ValueError... depending on the failure
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise RaySessionError(f"--address {address}: cannot connect to a Ray cluster "
                                  f"({type(exc).__name__}: {first})") from None
    _quiet_loggers()
    return {"version": ray.__version__, "address": address or "local", **settings,
            "token_auth": bool(authentication_utils.is_token_auth_enabled())}


def cluster_cpus(address: str) -> int:
    """The CPUs of the Ray cluster at ``address`` (what a dry-run schedules on); RaySessionError, one
    line, when it cannot be reached."""
    start(address=address)
    import ray

    try:
        return int(ray.cluster_resources().get("CPU", 0))
    finally:
        ray.shutdown()


def _quiet_loggers() -> None:
    """Ray Tune logs every trial error with its traceback; the runner prints one line per event instead
    and keeps the traceback in ``trials/<id>.error``."""
    for name in ("ray", "ray.tune", "ray.train", "ray.air"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


RAY_THREADS = ("ray_listen_error_messages", "ray_print_logs")  # the driver threads that print Ray's messages


class _ByThread(io.TextIOBase):
    """A stdout/stderr stand-in: what Ray's driver threads print goes to a log file, the rest through."""

    def __init__(self, real, log):
        self.real, self.log = real, log

    def write(self, text: str) -> int:
        target = self.log if threading.current_thread().name in RAY_THREADS else self.real
        return target.write(text)

    def flush(self) -> None:
        self.real.flush()
        self.log.flush()

    def isatty(self) -> bool:
        return self.real.isatty()

    def fileno(self) -> int:
        return self.real.fileno()


@contextmanager
def messages_to(path: Path):
    """Ray's multi-line driver messages (a worker died, ...) go to ``path`` instead of the terminal,
    where the runner prints one line per event; the file keeps them in the run folder."""
    with open(path, "a") as log:
        out, err = sys.stdout, sys.stderr
        sys.stdout, sys.stderr = _ByThread(out, log), _ByThread(err, log)
        try:
            yield
        finally:
            sys.stdout, sys.stderr = out, err
