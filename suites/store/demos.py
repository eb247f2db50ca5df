"""Demonstration files: the format, saving atomically and loading back safely.

A demonstration file is an ``.npz`` holding transitions (so replay-based learners such as DQfD can
use them too, not just (s, a) pairs) and a JSON ``meta`` record: format version, task, physics,
expert, seed, number of pairs, the expert's return during collection, and a SHA-256 of the arrays.
Loading checks all of it and fails with one line naming the file and the problem.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from suites.store.runs import atomic_write_bytes

FORMAT_VERSION = 1
ARRAYS = ("obs", "actions", "rewards", "next_obs", "terminated", "truncated")


class DemoFileError(Exception):
    """A demonstration file that is missing, unreadable, inconsistent or made for something else."""


@dataclass
class Demonstrations:
    obs: np.ndarray  # (N, d) float32, the state the expert acted in
    actions: np.ndarray  # (N,) int64
    rewards: np.ndarray  # (N,) float32, the task's reward
    next_obs: np.ndarray  # (N, d) float32
    terminated: np.ndarray  # (N,) bool
    truncated: np.ndarray  # (N,) bool (time limit, or the collection stopped mid-episode)
    meta: dict

    def __len__(self) -> int:
        return len(self.actions)

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in ARRAYS}

    @property
    def sha256(self) -> str:
        return content_hash(self.arrays())


def content_hash(arrays: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha256()
    for name in ARRAYS:
        a = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def save(demos: Demonstrations, path: str | Path) -> None:
    """Write atomically (temp file + rename), so a crash never leaves a half-written file."""
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array(json.dumps(demos.meta, sort_keys=True)), **demos.arrays())
    atomic_write_bytes(Path(path), buffer.getvalue())


def load(path: str | Path, expect: dict | None = None) -> Demonstrations:
    """Load and verify a demonstration file; ``expect`` lists metadata that must match (task, physics...)."""
    path = Path(path)

    def fail(problem: str):
        raise DemoFileError(f"{path}: {problem}")

    if not path.exists():
        fail("file not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            keys = set(data.files)
            missing = [k for k in ("meta", *ARRAYS) if k not in keys]
            if missing:
                fail(f"not a demonstration file (missing {', '.join(missing)})")
            arrays = {name: data[name] for name in ARRAYS}
            meta_text = str(data["meta"])
    except DemoFileError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        fail(f"unreadable, truncated or corrupt ({type(exc).__name__}: {exc})")
    try:
        meta = json.loads(meta_text)
    except json.JSONDecodeError:
        fail("metadata is not valid JSON (corrupt file)")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        fail(f"format version {version!r} is not supported (this suite reads version {FORMAT_VERSION})")
    n = len(arrays["actions"])
    if any(len(a) != n for a in arrays.values()) or n != meta.get("n_pairs"):
        fail(f"arrays disagree in length ({ {k: len(v) for k, v in arrays.items()} }, meta n_pairs={meta.get('n_pairs')})")
    if arrays["obs"].shape != arrays["next_obs"].shape or arrays["obs"].ndim != 2:
        fail(f"observation arrays have shapes {arrays['obs'].shape} and {arrays['next_obs'].shape}")
    if content_hash(arrays) != meta.get("sha256"):
        fail("content hash does not match its metadata (the file was modified or is corrupt)")
    for key, want in (expect or {}).items():
        if meta.get(key) != want:
            fail(f"made for {key}={meta.get(key)!r}, but {want!r} is required here")
    return Demonstrations(**arrays, meta=meta)
