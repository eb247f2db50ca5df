"""What a run ran on: the installed packages against the committed lock, the machine, the threads.

The lock (``requirements.lock`` at the checkout's root, made by pip-compile; see the README) pins
every package the install pulls in. :func:`package_drift` compares the installed distributions with
it: a package installed at another version than the locked one, or installed but not in the lock
at all, is drift. The lock pins public versions, which PyPI serves: a local build of the same release
(torch's ``2.13.0+cpu``) matches, and its label is recorded. The manifest records the lock's hash and the drift; ``run`` and ``check`` print
one warning line when there is any.
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import subprocess
from importlib import metadata
from pathlib import Path

from suites.locations import checkout, package_path
from suites.store.machines import TORCH_KERNELS, identity_key  # noqa: F401 (re-exported beside cpu_identity)

ROOT = checkout()  # None for an installed copy: no lock beside it, no git
LOCK_PATH = (ROOT or package_path()) / "requirements.lock"
PROJECT = "rlbnk-suite"
NOT_LOCKED = {"pip", PROJECT}  # the installer itself and this checkout
PACKAGES = ["numpy", "scipy", "torch", "numba", "llvmlite", "gymnasium", "pgmpy", "pandas", "pyarrow", "ray", "matplotlib",
            "seaborn"]


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def read_lock(path: Path = LOCK_PATH) -> dict[str, str]:
    """``name==version`` lines of a pip-compile lock -> {normalised name: version}."""
    pins = {}
    for line in path.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(?:\[[^\]]*\])?==([^\s;#]+)", line)
        if m:
            pins[_norm(m.group(1))] = m.group(2)
    return pins


def installed() -> dict[str, str]:
    """Installed distributions, without the copies packages vendor on their own path (Ray's
    ``thirdparty_files``, which ``import ray`` puts on ``sys.path``)."""
    return {_norm(d.metadata["Name"]): d.version for d in metadata.distributions()
            if d.metadata["Name"] and Path(d.locate_file("")).name != "thirdparty_files"}


def package_drift(lock_path: Path = LOCK_PATH, have: dict[str, str] | None = None) -> dict:
    """The lock's hash and every installed package that differs from it.

    Locked packages that are not installed are not drift: the lock covers the test extras too,
    and the run-only install leaves them out.
    """
    have = installed() if have is None else have
    if not lock_path.exists():
        return {"lock": None, "lock_sha256": None, "differs": {}}
    pins = read_lock(lock_path)
    differs = {name: {"installed": version, "locked": pins.get(name)}
               for name, version in sorted(have.items())
               if name not in NOT_LOCKED and not matches(version, pins.get(name))}
    return {"lock": lock_path.name, "lock_sha256": hashlib.sha256(lock_path.read_bytes()).hexdigest(),
            "differs": differs, "local_labels": local_labels(have)}


def matches(installed_version: str, pin: str | None) -> bool:
    """PEP 440's ``==`` for a lock pin: a pin without a local label (``torch==2.13.0``) is met by any
    local build of that release (``2.13.0+cpu``); a pin with one needs that very build."""
    if pin is None:
        return False
    return installed_version == pin or ("+" not in pin and installed_version.split("+", 1)[0] == pin)


def local_labels(have: dict[str, str]) -> dict[str, str]:
    """The local version labels of the installed builds (torch's ``cpu``): the lock pins public
    versions only, so which build of a release ran is recorded here."""
    return {name: version.split("+", 1)[1] for name, version in sorted(have.items()) if "+" in version}


def drift_warning(drift: dict, shown: int = 4) -> str | None:
    """One line for the terminal, or None when the environment is the locked one."""
    if drift["lock"] is None:
        return (f"warning: no {LOCK_PATH.name} beside the packages (not a checkout): the installed versions "
                "are recorded in the manifest but not checked")
    if not drift["differs"]:
        return None
    items = [f"{name} {d['installed']} (locked {d['locked']})" if d["locked"] else f"{name} {d['installed']} (not locked)"
             for name, d in drift["differs"].items()]
    more = f", and {len(items) - shown} more" if len(items) > shown else ""
    return (f"warning: {len(items)} installed package(s) differ from {drift['lock']}: " + ", ".join(items[:shown])
            + more + "; results may differ from the committed ones (`pip install -c requirements.lock -e .` restores it)")


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of /proc/cpuinfo (empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {}
    fields = {}
    for line in text.split("\n\n", 1)[0].splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields[key.strip()] = value.strip()
    return fields


def cpu_model() -> str:
    return _cpuinfo().get("model name") or platform.processor() or platform.machine()


def vector_isa(flags: set[str]) -> str:
    """The widest vector ISA the numeric kernels pick on a CPU with these /proc/cpuinfo flags: torch's
    AVX512 kernels need avx512f, bw, vl and dq; its AVX2 ones avx2 and fma (as do OpenBLAS's)."""
    if {"avx512f", "avx512bw", "avx512vl", "avx512dq"} <= flags:
        return "avx512"
    return "avx2" if {"avx2", "fma"} <= flags else "sse"


def blas_kernel() -> str | None:
    """The kernel family numpy's BLAS picked for this CPU (OpenBLAS's core type: Haswell, SkylakeX,
    Zen...), from threadpoolctl; its library's name where it does not say."""
    import numpy  # noqa: F401 (loads its BLAS, which threadpoolctl then finds)
    from threadpoolctl import threadpool_info

    for pool in threadpool_info():
        if pool.get("user_api") == "blas":
            return pool.get("architecture") or pool.get("internal_api")
    return None


AVX512_BLAS = ("SkylakeX", "Cooperlake", "SapphireRapids")  # OpenBLAS's core types with AVX-512 kernels


def kernel_warning() -> str | None:
    """One line where the environment, not OpenBLAS, chose the BLAS kernel (``OPENBLAS_CORETYPE``):
    the records then carry that kernel's digits, and an AVX-512 CPU held to AVX2 kernels runs its
    products slower (DQfD's update about 1.9x on a Zen 5; docs/performance.md). None otherwise."""
    forced = os.environ.get("OPENBLAS_CORETYPE")
    if not forced:
        return None
    kernel = blas_kernel()
    line = (f"note: OPENBLAS_CORETYPE={forced} in the environment chose OpenBLAS's kernel ({kernel}); "
            "the records carry its digits")
    flags = set(_cpuinfo().get("flags", "").split())
    if vector_isa(flags) == "avx512" and kernel not in AVX512_BLAS:
        line += (", and this AVX-512 CPU runs the BLAS products on AVX2 kernels, slower "
                 "(`env -u OPENBLAS_CORETYPE` lets OpenBLAS choose)")
    return line


def cpu_identity() -> dict:
    """What sets this machine's speed and the last digits of its results: the CPU (vendor, family,
    model, name), the vector ISA the kernels use, numpy's BLAS kernel and torch's (which follows the
    ISA; torch is not imported for it). Rates and published timings are keyed by :func:`identity_key`."""
    info = _cpuinfo()
    isa = vector_isa(set(info.get("flags", "").split())) if info else platform.machine()
    as_int = lambda v: int(v) if v and v.isdigit() else None  # noqa: E731
    return {"vendor": info.get("vendor_id") or platform.machine(), "family": as_int(info.get("cpu family")),
            "model": as_int(info.get("model")), "name": cpu_model(), "isa": isa, "blas": blas_kernel(),
            "torch": TORCH_KERNELS.get(isa, "DEFAULT")}


def compute_info() -> dict:
    """The numeric stack: torch's CPU kernels, numpy's BLAS, and the thread counts of this process.

    torch picks its vectorised kernels by CPU capability (AVX2, AVX512...) and OpenBLAS by CPU
    architecture; either can change floating-point rounding, so both are part of the result.
    """
    import numpy as np
    import torch
    from threadpoolctl import threadpool_info

    blas = np.show_config(mode="dicts").get("Build Dependencies", {}).get("blas", {})
    pools = [{k: p.get(k) for k in ("user_api", "internal_api", "version", "architecture", "num_threads")}
             for p in threadpool_info()]
    return {
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "numpy_blas": {"name": blas.get("name"), "version": blas.get("version")},
        "thread_pools": pools,
        "torch_threads": torch.get_num_threads(),
        "thread_env": {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
                       if k in os.environ},
        "blas_env": {k: v for k, v in os.environ.items() if k.startswith("OPENBLAS_") and k != "OPENBLAS_NUM_THREADS"},
    }


def environment_info() -> dict:
    have = installed()
    return {
        "python": platform.python_version(),
        "packages": {name: have.get(_norm(name)) for name in PACKAGES},
        "environment": package_drift(have=have),
        "git": git_info(),
        "machine": {"platform": platform.platform(), "processor": platform.machine(), "cpu_model": cpu_model(),
                    "cpu": cpu_identity(), "cpus": os.cpu_count(), "node": platform.node()},
        "compute": compute_info(),
    }


def git_info() -> dict:
    if ROOT is None:
        return {"commit": None, "dirty": None}
    try:
        head = subprocess.run(["git", "rev-parse", "--verify", "-q", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, timeout=5)
        commit = head.stdout.strip() if head.returncode == 0 else ""
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit or None, "dirty": bool(dirty) if commit else None}
