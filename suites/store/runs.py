"""A run folder: one per run, tidy per-episode records, a manifest.

    <run_dir>/manifest.json        resolved suite, versions, git commit, machine, seeds, trials, artifacts
    <run_dir>/trials/<id>.parquet  the records of one finished seed's trial (written by its block, atomically)
    <run_dir>/trials/<id>.json     the worker and block it ran in (node, CPU, torch kernels, BLAS, threads)
    <run_dir>/trials/<id>.error    the traceback of a block that failed, for each of its unfinished seeds
    <run_dir>/records.parquet      all trials' records, plus records.csv
    <run_dir>/artifacts/           shared demonstrations and knowledge modules
    <run_dir>/policies/<id>.npz    each seed's final policy (``suites.store.policies``), written before its records
    <run_dir>/evaluations/         saved policies under new conditions (``python -m suites evaluate``)
    <run_dir>/report/              figures and tables (``python -m suites report``)
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: pandas is imported where frames are made
    import pandas as pd

# the conditions an episode ran in, as numbers (NaN where they do not apply), so that
# ``groupby("noise_phi")`` needs no parsing of setting names: the sparse-reward period T (NaN: dense
# reward), the observation noise Phi (0: none), and CartPole's physics (NaN for the PLE games)
PHYSICS_COLUMNS = ["pole_length", "cart_mass", "pole_mass", "gravity", "force_mag", "tau"]  # suites.envs.cartpole.PHYSICS
SETTING_COLUMNS = ["reward_T", "noise_phi", *PHYSICS_COLUMNS]
COLUMNS = ["suite", "setting", "method", "seed", "phase", "after_episode", "episode", "env_steps", "length",
           "true_return", "agent_return", "knowledge_share", "wall_time", *SETTING_COLUMNS]
# phase "train": a learning episode; "eval": a greedy or fixed-policy episode. after_episode: the
# training episode an evaluation follows (a learner's checkpoint, or the last one for a noise
# evaluation); 0 where no training precedes it (fixed policies) and on training rows. The row kinds
# and the functions that select them: suites.store.phases.
SORT_KEYS = ["setting", "method", "seed", "phase", "after_episode", "episode"]  # one row per key
WALL_TIME_COLUMNS = ["wall_time"]  # the only fields allowed to differ between two runs of one seed


RUN_FORMAT = 1  # bumped when the run folder's layout or the manifest's fields change


def artifact_path(spec: dict, seed: int, kind: str) -> str | None:
    """Seed ``seed``'s demonstrations (``kind = "demos"``) or knowledge module (``"knowledge"``) in a
    block's trial spec (``suites.execution.trial.make_spec``): its own where each seed has its own
    (``seed_artifacts``), else the block's shared one (or None)."""
    own = spec.get("seed_artifacts")
    return own[str(seed)][kind] if own else spec.get(f"{kind}_path")


def trial_id(setting: str, method: str, seed: int) -> str:
    """The name of one trial's files in ``trials/``."""
    return f"{setting}__{method}__seed{seed}"


class RunDirError(Exception):
    """A run folder that cannot be read or written as asked."""


def check_writable(folder: Path, what: str) -> None:
    """Raise :class:`RunDirError` (one line) unless ``folder`` can be created and written.

    Tries it for real (a read-only or virtual file system can refuse what the permission bits allow)
    and removes whatever it made, so a refused run leaves nothing behind.
    """
    folder = Path(folder)
    created: list[Path] = []
    try:
        missing, p = [], folder
        while not p.exists():
            missing.append(p)
            p = p.parent
        if not p.is_dir():
            raise RunDirError(f"{what} {folder}: {p} is not a folder")
        for d in reversed(missing):
            d.mkdir()
            created.append(d)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise RunDirError(f"{what} {folder}: cannot be created or written ({exc.strerror or exc})") from None
    finally:
        for d in reversed(created):
            try:
                d.rmdir()
            except OSError:
                pass


def _umask() -> int:
    mask = os.umask(0)  # the only portable read of the umask is to set it; put it straight back
    os.umask(mask)
    return mask


TEMP_SUFFIX = ".tmp"  # atomic_write_bytes's temporaries: ".<name>.<random>.tmp" beside the file


def remove_temporaries(folder: Path) -> None:
    """Delete the temporaries a killed writer left in ``folder`` (call only while nothing writes there)."""
    for stale in Path(folder).glob(f".*{TEMP_SUFFIX}"):
        stale.unlink(missing_ok=True)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``path`` whole or not at all (a temporary file, then a rename), with the mode a plain
    ``open()`` would give it: mkstemp creates 0600, which would hide a shared results folder from the lab."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_trial(run_dir: Path, trial_id: str, frame: pd.DataFrame, info: dict | None = None) -> Path:
    """The trial's records, and before them its ``info`` (the worker it ran on): the parquet file
    is what marks a trial finished, so it comes last."""
    path = run_dir / "trials" / f"{trial_id}.parquet"
    if info is not None:
        atomic_write_bytes(path.with_suffix(".json"), json.dumps(info, indent=1, sort_keys=True).encode())
    atomic_write_bytes(path, frame[COLUMNS].to_parquet(index=False))
    (run_dir / "trials" / f"{trial_id}.error").unlink(missing_ok=True)  # an earlier attempt's failure
    return path


def records_bytes(frame: pd.DataFrame) -> bytes:
    """A trial's records as the bytes of its ``trials/<id>.parquet`` (what a worker sends the driver)."""
    return frame[COLUMNS].to_parquet(index=False)


def write_trial_records(run_dir: Path, trial_id: str, records: bytes, info: dict | None = None) -> Path:
    """:func:`write_trial` of records already made bytes (:func:`records_bytes`): ``info`` first, the
    parquet file, which marks the trial finished, last."""
    path = run_dir / "trials" / f"{trial_id}.parquet"
    if info is not None:
        atomic_write_bytes(path.with_suffix(".json"), json.dumps(info, indent=1, sort_keys=True).encode())
    atomic_write_bytes(path, records)
    (run_dir / "trials" / f"{trial_id}.error").unlink(missing_ok=True)  # an earlier attempt's failure
    return path


def write_trial_error(run_dir: Path, trial_id: str, text: str) -> None:
    """Append this attempt's traceback: retries keep the history of every failed attempt."""
    path = run_dir / "trials" / f"{trial_id}.error"
    before = path.read_text() if path.exists() else ""
    attempt = before.count("--- attempt ") + 1
    atomic_write_bytes(path, (before + f"--- attempt {attempt}\n{text}").encode())


def trial_info(run_dir: Path, trial_id: str) -> dict | None:
    path = run_dir / "trials" / f"{trial_id}.json"
    return json.loads(path.read_text()) if path.exists() else None


def finished_trials(run_dir: Path) -> set[str]:
    return {p.stem for p in (run_dir / "trials").glob("*.parquet")}


def gather(run_dir: Path) -> pd.DataFrame:
    """The finished trials' records, sorted (so the order is stable); writes nothing."""
    import pandas as pd  # here, not at the top: the command line's start-up stays without pandas

    files = sorted((run_dir / "trials").glob("*.parquet"))
    if not files:
        return pd.DataFrame(columns=COLUMNS)
    manifest = _manifest_if_any(run_dir)
    frame = pd.concat([with_setting_columns(with_after_episode(pd.read_parquet(f)), manifest) for f in files],
                      ignore_index=True)[COLUMNS]
    return frame.sort_values(SORT_KEYS, kind="stable").reset_index(drop=True)


def combine(run_dir: Path) -> pd.DataFrame:
    """Gather the trial files into records.parquet and records.csv."""
    frame = gather(run_dir)
    atomic_write_bytes(run_dir / "records.parquet", frame.to_parquet(index=False))
    atomic_write_bytes(run_dir / "records.csv", frame.to_csv(index=False).encode())
    return frame


def setting_columns(setting: dict, env: str) -> dict[str, float]:
    """The setting columns of a (manifest or trial-spec) setting's own rows; ``noise_phi`` is 0 here
    (its noise rows set their Phi). ``env``: the task's environment: the physics columns are filled
    for an env kind with physics (CartPole: its defaults, then the setting's), NaN for the others."""
    from suites.envs.kind import UnknownEnvError, env_kind

    try:
        defaults = env_kind(env).physics if env else {}
    except UnknownEnvError:
        defaults = {}
    physics = {name: default for name, (default, _) in defaults.items()} | (setting.get("physics") or {})
    return {"reward_T": float(setting["sparse_T"]) if setting.get("sparse_T") else math.nan, "noise_phi": 0.0,
            **{name: float(physics[name]) if defaults and name in physics else math.nan for name in PHYSICS_COLUMNS}}


def with_setting_columns(frame: pd.DataFrame, manifest: dict | None) -> pd.DataFrame:
    """Records written before the setting columns existed get them from the run's manifest (its
    settings, their noise levels and tasks); rows of a setting the manifest does not name stay NaN."""
    missing = [c for c in SETTING_COLUMNS if c not in frame]
    if not missing:
        return frame
    values: dict[str, dict] = {}
    if manifest is not None:
        from suites.definition.registry import load_tasks, noise_setting_name

        tasks = load_tasks()
        for setting in (manifest.get("suite") or {}).get("settings", []):
            task = tasks.get(setting.get("task"))
            own = setting_columns(setting, task.env if task else "")
            values[setting["name"]] = own
            for phi in setting.get("noise", []):
                values[noise_setting_name(setting["name"], phi)] = {**own, "noise_phi": float(phi)}
    import pandas as pd

    filled = pd.DataFrame([values.get(name, {}) for name in frame["setting"]], index=frame.index,
                          columns=SETTING_COLUMNS, dtype=float)
    return frame.assign(**{c: filled[c] for c in missing})


def with_after_episode(frame: pd.DataFrame) -> pd.DataFrame:
    """Records written before the evaluation checkpoints have no ``after_episode``: their rows are
    training rows and fixed-policy or noise evaluations, read as 0 (noise rows are told apart by
    their setting, so they stay noise rows)."""
    if "after_episode" not in frame:
        frame = frame.assign(after_episode=0)
    elif frame["after_episode"].isna().any() or frame["after_episode"].dtype != "int64":
        frame = frame.assign(after_episode=frame["after_episode"].fillna(0).astype("int64"))
    return frame


def read_records(run_dir: Path) -> pd.DataFrame:
    import pandas as pd

    path = run_dir / "records.parquet"
    if not path.exists():
        raise RunDirError(f"{run_dir}: no records.parquet (not a finished run folder)")
    try:
        frame = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for damaged files
        raise RunDirError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from None
    for column in WALL_TIME_COLUMNS:  # a published run's records leave the clock out (suites.publish)
        if column not in frame:
            frame[column] = float("nan")
    return with_setting_columns(with_after_episode(frame), _manifest_if_any(run_dir))


def is_published(folder: Path) -> bool:
    """A folder ``suites publish`` wrote (records and a manifest, no trial files)."""
    manifest = _manifest_if_any(folder)
    return bool(manifest and manifest.get("published")) and not (Path(folder) / "trials").is_dir()


def unpack(published: Path, run_dir: Path) -> int:
    """A published run (whole or ``--partial``) as a run folder ``--resume`` continues: one trial
    file per seed from its records (their ``wall_time`` is gone: NaN), its knowledge modules, its
    manifest (status interrupted). Returns the trials unpacked."""
    import pandas as pd

    manifest = _manifest_if_any(published)
    if not is_published(published) or manifest is None:
        raise RunDirError(f"{published}: not a published run folder")
    if run_dir.exists() and any(run_dir.iterdir()):
        raise RunDirError(f"{run_dir}: not empty; a published run is unpacked into a new folder")
    records = pd.read_parquet(published / "records.parquet")
    for column in WALL_TIME_COLUMNS:
        records[column] = float("nan")
    (run_dir / "trials").mkdir(parents=True)
    count = 0
    for (setting, method, seed), rows in records.groupby(["setting", "method", "seed"], sort=True):
        atomic_write_bytes(run_dir / "trials" / f"{trial_id(setting, method, int(seed))}.parquet",
                           rows[COLUMNS].to_parquet(index=False))
        count += 1
    (run_dir / "artifacts").mkdir()
    for path in sorted((published / "artifacts").glob("*")):
        atomic_write_bytes(run_dir / "artifacts" / path.name, path.read_bytes())
    kept = {k: v for k, v in manifest.items() if k not in ("published", "partial")}
    kept.update(status="interrupted", unpacked_from=Path(published).name)
    write_manifest(run_dir, kept)
    return count


def _manifest_if_any(run_dir: Path) -> dict | None:
    path = Path(run_dir) / "manifest.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def definitions_of(run_dir: Path) -> dict:
    """The tasks and methods a run's suite file brought (``suite.definitions``; {} for a built-in suite)."""
    return ((_manifest_if_any(run_dir) or {}).get("suite") or {}).get("definitions") or {}


def read_manifest(run_dir: Path, require: tuple[str, ...] = ()) -> dict:
    """The manifest of a run folder; ``require``: fields the caller needs (a one-line error if absent)."""
    path = run_dir / "manifest.json"
    if not path.exists():
        raise RunDirError(f"{run_dir}: no manifest.json (not a run folder)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{path}: not valid JSON ({exc})") from None
    if manifest.get("run_format") != RUN_FORMAT:
        raise RunDirError(f"{path}: run format {manifest.get('run_format')!r}, this suite reads {RUN_FORMAT} "
                          "(made by another version of the suite)")
    missing = [key for key in require if key not in manifest]
    if missing:
        raise RunDirError(f"{path}: no '{missing[0]}' field (the run did not get far enough to record it)")
    return manifest


def manifest_sha256(run_dir: Path) -> str:
    """Names one run's manifest in tables made from it (the README's results)."""
    return hashlib.sha256((run_dir / "manifest.json").read_bytes()).hexdigest()


def write_manifest(run_dir: Path, manifest: dict) -> None:
    atomic_write_bytes(run_dir / "manifest.json", json.dumps(manifest, indent=1, sort_keys=True, default=str).encode())
