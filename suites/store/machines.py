"""The machine a run records: its CPUs (:func:`run_cpus`) and its CPU identity (``manifest["machine"]
["cpu"]``, each worker's ``cpu``) and how that prints. This machine's own is
``suites.execution.provenance.cpu_identity``.

Speed and the last digits of every result depend on the CPU and on the kernels its libraries pick
for it (torch by vector ISA, OpenBLAS by core type), not on its marketing name: "AMD EPYC" is a Zen 1
with AVX2 kernels and a Zen 4 with AVX-512 ones. So measured rates are keyed by :func:`identity_key`.
"""

from __future__ import annotations

ISA_NAMES = {"avx512": "AVX-512", "avx2": "AVX2", "sse": "SSE"}
TORCH_KERNELS = {"avx512": "AVX512", "avx2": "AVX2"}  # torch.backends.cpu.get_cpu_capability() by ISA


def identity_key(identity: dict) -> str:
    """One line naming a CPU identity; two machines share rates only when theirs are equal. Unknown
    fields (an older run's manifest) print as ?, so such a run matches no machine."""
    unknown = lambda v: "?" if v is None else v  # noqa: E731
    return (f"{unknown(identity.get('vendor'))} family {unknown(identity.get('family'))} model "
            f"{unknown(identity.get('model'))}, {ISA_NAMES.get(identity.get('isa'), unknown(identity.get('isa')))}, "
            f"OpenBLAS {unknown(identity.get('blas'))}, torch {unknown(identity.get('torch'))}")


def identity_label(identity: dict) -> str:
    return f"{identity.get('name') or 'a CPU'} ({identity_key(identity)})"


def run_identity(manifest: dict) -> dict:
    """The CPU identity a run's manifest records; for a run from before it did, the parts its manifest
    has (the CPU's name, torch's kernels, numpy's BLAS kernel), family and model unknown."""
    machine = manifest.get("machine") or {}
    if machine.get("cpu"):
        return machine["cpu"]
    compute = manifest.get("compute") or {}
    blas = next((p.get("architecture") for p in compute.get("thread_pools") or [] if p.get("user_api") == "blas"),
                None)
    torch = compute.get("torch_cpu_capability")
    isa = {v: k for k, v in TORCH_KERNELS.items()}.get(torch)
    return {"vendor": None, "family": None, "model": None, "name": machine.get("cpu_model"), "isa": isa,
            "blas": blas, "torch": torch}


def run_cpus(manifest: dict) -> int:
    """The CPUs a run's Ray had: its ``--num-cpus``, else the machine's."""
    command = [str(a) for a in manifest.get("command") or []]
    for i, arg in enumerate(command):
        if arg == "--num-cpus" and i + 1 < len(command) and command[i + 1].isdigit():
            return int(command[i + 1])
        if arg.startswith("--num-cpus="):
            return int(arg.split("=", 1)[1])
    return int((manifest.get("machine") or {}).get("cpus") or 1)
