"""``python -m suites evaluate``: every saved policy of a run (``suites.store.policies``) under a new
condition, as evaluation records beside the run: ``evaluations/<condition>.parquet`` (+ ``.csv``), the
run's columns (``suites.store.runs.COLUMNS``), ``phase = "eval"``, ``after_episode`` the training the
policy had, and a setting that names the condition (``cartpole@noise0.30``, ``cartpole@gravity12``).
The run's own records are never touched.

- ``physics``: the setting's MDP (its sparse-reward wrapper included) with some CartPole physics
  changed, and the protocol of a greedy checkpoint (``suites.execution.evaluation.greedy_episodes``:
  EVAL_EPISODES episodes on the final checkpoint's seeds). The starts are those of the final
  checkpoint, so the change of return is the physics' alone, and the setting's own physics give
  back the final checkpoint's rows.
- ``noise``: the noise suite's protocol (``suites.execution.trial.noise_rows``): ``noisy_returns`` in
  the setting's MDP, as many rollouts as the noise setting (the policy's own setting's when it has
  noise levels, else the ``noise`` suite's; a smoke run's, its smoke count), from environment seed
  ``NOISE_SEED_OFFSET + 100 s + j``, where j is Phi's place in that setting's noise levels (so Phi =
  0.30 gets the seeds the noise suite gives it; a Phi it lacks gets j = the number of levels). Rows of
  one seed and Phi: ``episode`` 1..rollouts, ``env_steps`` their running sum, as in the trial.

Both are CartPole's (the noise protocol steps gymnasium's vector CartPole); saved policies of other
tasks are skipped, with one line saying so.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pandas as pd

from suites.definition.registry import extended, load_suite, load_tasks
from suites.envs.cartpole import PHYSICS, check_physics
from suites.envs.vector import make_vector_env
from suites.execution.evaluation import greedy_episodes, make_vector_cartpole, noisy_returns
from suites.execution.trial import NOISE_SEED_OFFSET
from suites.store.policies import SavedPolicy, load_policy, read_meta, saved_policies
from suites.store.runs import (COLUMNS, RunDirError, atomic_write_bytes, check_writable, definitions_of,
                               read_manifest, setting_columns)

FOLDER = "evaluations"
NOISE_SUITE = "noise"  # whose setting's protocol a noise evaluation follows


def parse_physics_item(text: str) -> tuple[str, float]:
    """``KEY=VALUE`` -> (key, value) with KEY a CartPole physics field; ``ValueError`` (one line) else."""
    key, sep, value = text.partition("=")
    if not sep:
        raise ValueError(f"{text!r} is not KEY=VALUE; keys: {', '.join(PHYSICS)}")
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"{text!r}: {value!r} is not a number") from None
    return key, check_physics({key: number})[key]


def check_noise(phi: float) -> float:
    if not (math.isfinite(phi) and phi >= 0):
        raise ValueError(f"Phi must be a finite number >= 0, got {phi}")
    return float(phi)


def physics_label(physics: dict) -> str:
    return "+".join(f"{k}{v:g}" for k, v in physics.items())


def noise_label(phi: float) -> str:
    return f"noise{phi:.2f}"


def noise_protocol(saved: SavedPolicy, smoke: bool) -> tuple[list[float], int]:
    """(the noise levels whose places give the seeds, rollouts per level) for this policy."""
    setting = saved.meta["setting"]
    if setting.get("noise"):
        return list(setting["noise"]), int(setting["noise_rollouts"])
    suite = load_suite(NOISE_SUITE)
    reference = suite.settings[0]
    rollouts = min(reference.noise_rollouts, suite.smoke_noise_rollouts) if smoke else reference.noise_rollouts
    return list(reference.noise), rollouts


def _row(saved: SavedPolicy, env: str, setting: str, k: int, env_steps: int, length: int, true_return: float,
         agent_return: float, share: float, wall: float, physics: dict | None = None, phi: float = 0.0) -> dict:
    """One record; its setting columns are the MDP it ran in (``physics`` changed) and its Phi."""
    meta = saved.meta
    mdp = {**meta["setting"], "physics": {**meta["setting"]["physics"], **(physics or {})}}
    return {"suite": meta["suite"], "setting": setting, "method": saved.method, "seed": saved.seed, "phase": "eval",
            "after_episode": meta["after_episode"], "episode": k + 1, "env_steps": int(env_steps),
            "length": int(length), "true_return": float(true_return), "agent_return": float(agent_return),
            "knowledge_share": float(share), "wall_time": wall,
            **setting_columns(mdp, env), "noise_phi": float(phi)}


def physics_rows(saved: SavedPolicy, task, physics: dict) -> list[dict]:
    """The final checkpoint's episodes, replayed in the setting's MDP with ``physics`` changed."""
    began = time.perf_counter()
    setting = saved.meta["setting"]
    seeds = saved.meta["eval_seeds"]
    venv = make_vector_env(task, len(seeds), {**setting["physics"], **physics}, setting["sparse_T"],
                           setting["sparse_flush"])
    result = greedy_episodes(saved.decide_batch, venv, seeds)
    wall = time.perf_counter() - began
    name = f"{saved.setting}@{physics_label(physics)}"
    return [_row(saved, task.env, name, k, saved.meta["env_steps"], result["length"][k], result["true_return"][k],
                 result["agent_return"][k], result["knowledge_share"][k], wall, physics=physics)
            for k in range(len(seeds))]


def noise_rows(saved: SavedPolicy, task, phis: list[float], smoke: bool) -> list[dict]:
    """``noisy_returns`` at each Phi, with the noise setting's rollouts and seeds (module docstring)."""
    began = time.perf_counter()
    reference, rollouts = noise_protocol(saved, smoke)
    envs = make_vector_cartpole(rollouts, saved.meta["setting"]["physics"], task.max_episode_steps)
    rows = []
    for phi in phis:
        j = next((i for i, level in enumerate(reference) if math.isclose(level, phi, abs_tol=1e-12)), len(reference))
        returns, lengths = noisy_returns(saved.act_batch, envs, phi, NOISE_SEED_OFFSET + 100 * saved.seed + j)
        steps = lengths.cumsum()
        wall = time.perf_counter() - began
        name = f"{saved.setting}@{noise_label(phi)}"
        rows += [_row(saved, task.env, name, i, steps[i], lengths[i], returns[i], returns[i], math.nan, wall, phi=phi)
                 for i in range(len(returns))]
    envs.close()
    return rows


def summary_table(frame: pd.DataFrame) -> str:
    """Mean ± std over seeds of each seed's mean return, per (setting, method)."""
    from suites.analysis.tables import markdown_table

    per_seed = frame.groupby(["setting", "method", "seed"], sort=True)["true_return"].mean()
    rows = []
    for (setting, method), values in per_seed.groupby(level=["setting", "method"], sort=True):
        std = values.std(ddof=1) if len(values) > 1 else float("nan")
        spread = f" ± {std:.1f}" if len(values) > 1 else ""
        rows.append([setting, method, f"{values.mean():.1f}{spread}", str(len(values))])
    return markdown_table(["setting", "method", "return (mean ± std over seeds)", "seeds"], rows)


def reevaluate(run_dir: Path, physics: dict | None = None, noise: list[float] | None = None,
               log=print) -> tuple[Path, pd.DataFrame]:
    """Evaluate every saved CartPole policy of ``run_dir`` under ``physics`` or ``noise``; returns the
    parquet file written and its records."""
    if (physics is None) == (noise is None):
        raise ValueError("give physics or noise, not both")
    with extended(definitions_of(Path(run_dir))):  # a suite file's own tasks and methods
        return _reevaluate(Path(run_dir), physics, noise, log)


def _reevaluate(run_dir: Path, physics: dict | None, noise: list[float] | None, log) -> tuple[Path, pd.DataFrame]:
    if not run_dir.is_dir():
        raise RunDirError(f"{run_dir}: no such run folder")
    files = saved_policies(run_dir)
    if not files:
        raise RunDirError(f"{run_dir}: no saved policies (no policies/*.npz: a run from before policies were "
                          "saved, or of fixed policies only)")
    tasks = load_tasks()
    metas = {path: read_meta(path) for path in files}
    # the policies of env kinds with physics to change and the batched noise evaluation (CartPole's)
    cartpole = [path for path, meta in metas.items() if (kind := tasks[meta["task"]].kind).physics and kind.noise]
    others = sorted({meta["setting"]["name"] for path, meta in metas.items() if path not in cartpole})
    if not cartpole:
        raise RunDirError(f"{run_dir}: no saved CartPole policy (noise and physics re-evaluations are CartPole's); "
                          f"saved: {', '.join(others)}")
    if others:
        log(f"skipped (not CartPole): {', '.join(others)}")
    label = physics_label(physics) if physics is not None else "noise" + "+".join(f"{phi:.2f}" for phi in noise)
    out = run_dir / FOLDER / f"{label}.parquet"
    check_writable(out.parent, "evaluations folder")
    smoke = bool(read_manifest(run_dir).get("smoke")) if (run_dir / "manifest.json").exists() else False
    rows = []
    for path in cartpole:
        saved = load_policy(path, run_dir)
        task = tasks[saved.meta["task"]]
        rows += physics_rows(saved, task, physics) if physics is not None else noise_rows(saved, task, noise, smoke)
    frame = pd.DataFrame(rows, columns=COLUMNS)
    atomic_write_bytes(out, frame.to_parquet(index=False))
    atomic_write_bytes(out.with_suffix(".csv"), frame.to_csv(index=False).encode())
    log(summary_table(frame))
    log(f"wrote {out} ({len(frame)} records of {len(cartpole)} policies)")
    return out, frame
