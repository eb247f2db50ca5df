"""What travels between the driver and the trial workers besides the spec: the driver alone writes the run folder.

Out, to the workers: the run's artifacts (demonstrations and knowledge modules of ``RUN/artifacts``,
and the cached pre-trainings the blocks will load) as bytes, put once into Ray's object store (the
runner hands them to Tune's ``with_parameters``). A worker writes the ones its block names into a
scratch folder of its own and reads them there (:func:`localized`), so it needs no file system in
common with the driver.

Back, to the driver: each finished seed's records, policy and worker info, the traceback of a
failed block, and a pre-training a worker made, as messages (:func:`seed_message`...) on a Ray queue.
The queue's actor holds a message once ``put`` returns; the driver drains it in a thread and writes
each message at once (:class:`Inbox`, :func:`deliver`), so a seed's records are in the run folder
seconds after the seed finished, while its block still trains (Tune's own results would reach the
driver only with the block's next report). Written as before: atomically, the policy and the worker
info first, the records last (they mark the seed finished; resume and retries go by them).

A trial run in the driver's own process (tests) delivers straight into the folder (:class:`RunFolder`).
"""

from __future__ import annotations

import queue as stdlib_queue
import threading
from pathlib import Path

from suites.store import policies, runs

ARTIFACTS = "artifacts"  # the names of the bytes shipped: "artifacts/<file>" and "pretrained/<file>" (the cache's)
PRETRAINED = "pretrained"


# ------------------------------------------------------------------------------------ worker side
def seed_message(trial_id: str, records: bytes, info: dict, policy: bytes | None) -> dict:
    return {"kind": "seed", "trial": trial_id, "records": records, "info": info, "policy": policy}


def error_message(trial_id: str, text: str) -> dict:
    return {"kind": "error", "trial": trial_id, "text": text}


def cache_message(name: str, data: bytes) -> dict:
    """A file the worker made for the shared cache (``pretrained/<file>``), for the driver to keep."""
    return {"kind": "cache", "name": name, "data": data}


class RunFolder:
    """Delivers a trial's messages straight into the run folder: a trial in the driver's process."""

    def __init__(self, run_dir: Path, cache_dir: Path):
        self.run_dir, self.cache_dir = Path(run_dir), Path(cache_dir)

    def send(self, message: dict) -> None:
        deliver(self.run_dir, self.cache_dir, message)


class QueueOutbox:
    """Sends a worker's messages to the driver's queue; ``put`` returns once the queue's actor holds it."""

    def __init__(self, queue):
        self.queue = queue

    def send(self, message: dict) -> None:
        self.queue.put(message)


def shipped_names(spec: dict) -> list[str]:
    """The artifact files a block reads (its demonstrations and knowledge modules), as shipped names."""
    paths = [spec.get("demos_path"), spec.get("knowledge_path")]
    for own in (spec.get("seed_artifacts") or {}).values():
        paths += [own["demos"], own["knowledge"]]
    return list(dict.fromkeys(f"{ARTIFACTS}/{Path(p).name}" for p in paths if p))


def localized(spec: dict, shipped: dict[str, bytes], scratch: Path, shared_cache: bool) -> dict:
    """The spec with its artifact paths pointing at copies in ``scratch`` of the shipped bytes (same
    file names, so a policy references its knowledge module as the run folder names it). Unless
    ``shared_cache`` (the worker runs on the driver's node, so the cache folder is its own too), the
    cache becomes a folder of ``scratch`` holding the shipped pre-trainings."""
    spec = dict(spec)
    folder = scratch / ARTIFACTS
    folder.mkdir(parents=True, exist_ok=True)

    def local(path):
        if path is None:
            return None
        name = Path(path).name
        target = folder / name
        if not target.exists():
            target.write_bytes(shipped[f"{ARTIFACTS}/{name}"])
        return str(target)

    spec["demos_path"], spec["knowledge_path"] = local(spec.get("demos_path")), local(spec.get("knowledge_path"))
    if spec.get("seed_artifacts"):
        spec["seed_artifacts"] = {seed: {"demos": local(own["demos"]), "knowledge": local(own["knowledge"])}
                                  for seed, own in spec["seed_artifacts"].items()}
    if not shared_cache:
        cache = scratch / "cache"
        (cache / PRETRAINED).mkdir(parents=True, exist_ok=True)
        for name, data in shipped.items():
            if name.startswith(PRETRAINED + "/"):
                (cache / name).write_bytes(data)
        spec["cache_dir"] = str(cache)
    return spec


# ------------------------------------------------------------------------------------ driver side
def shipment(run_dir: Path, cache_dir: Path, specs: list[dict], pretrained: list[str]) -> dict[str, bytes]:
    """The bytes the blocks read: the artifacts they name, and ``pretrained`` (names under the cache
    folder, ``pretrained/<file>``) where the cache has them."""
    out = {}
    for spec in specs:
        for name in shipped_names(spec):
            out.setdefault(name, (Path(run_dir) / name).read_bytes())
    for name in pretrained:
        path = Path(cache_dir) / name
        if path.exists():
            out[name] = path.read_bytes()
    return out


def deliver(run_dir: Path, cache_dir: Path, message: dict) -> None:
    """Write one message into the run folder (or, a pre-training, into the cache)."""
    kind = message["kind"]
    if kind == "seed":
        if message["policy"] is not None:  # before the records, which mark the seed finished
            runs.atomic_write_bytes(policies.policy_path(run_dir, message["trial"]), message["policy"])
        runs.write_trial_records(run_dir, message["trial"], message["records"], message["info"])
    elif kind == "error":
        if message["trial"] not in runs.finished_trials(run_dir):  # finished in an earlier attempt: stays so
            runs.write_trial_error(run_dir, message["trial"], message["text"])
    elif kind == "cache":
        path = Path(cache_dir) / message["name"]
        if not path.exists():  # the same inputs and code make the same file: the first one stays
            runs.atomic_write_bytes(path, message["data"])
    else:
        raise ValueError(f"unknown message kind {kind!r}")


class Inbox:
    """The driver's end: a Ray queue (its actor on the driver's node, using no CPU) drained by a
    thread that writes each message as it comes. ``close`` writes what is still queued and stops;
    the first error writing (a full disk) is raised there."""

    def __init__(self, run_dir: Path, cache_dir: Path):
        import ray
        from ray.util.queue import Queue
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        self.run_dir, self.cache_dir = Path(run_dir), Path(cache_dir)
        self.node = ray.get_runtime_context().get_node_id()
        self.queue = Queue(actor_options={"num_cpus": 0, "scheduling_strategy":
                                          NodeAffinitySchedulingStrategy(self.node, soft=True)})
        self.delivered = 0
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._drain, name="suites-inbox", daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        from ray.util.queue import Empty

        while True:
            try:
                message = self.queue.get(timeout=0.5)
            except (Empty, stdlib_queue.Empty):
                if self._stop.is_set():
                    return
                continue
            except Exception as exc:  # the queue's actor is gone (Ray shutting down)
                self._error = self._error or exc
                return
            try:
                deliver(self.run_dir, self.cache_dir, message)
                self.delivered += 1
            except Exception as exc:
                self._error = exc
                return

    def close(self, raise_error: bool = True) -> None:
        """Write every message still queued (all a finished block sent: its puts returned before it
        did), then stop the thread."""
        self._stop.set()
        self._thread.join()
        if self._error is not None and raise_error:
            raise self._error
