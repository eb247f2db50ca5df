"""``python -m suites watch``: a saved policy (``suites.store.policies``) playing, as an animated GIF.

The policy plays the episodes of its final greedy checkpoint: the setting's MDP (sparse-reward
wrapper included) with one row per checkpoint seed, stepped and decided as one batch, exactly as the
trial evaluated it (``suites.execution.evaluation.greedy_episodes``), so episode k's return and
knowledge share are those of the run's records (``after_episode`` = the last training episode,
``episode`` = k). Episodes 1..K are drawn, one frame per decision and one for the end of the
episode, each from a replay of the batch (so one frame is in memory at a time); RLBNK-switch's frames also show the knowledge module's share of the decisions so far and
which module took this one. Behaviour cloning, which has no checkpoints, plays the same seeds.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from suites import learners
from suites.definition.registry import extended, load_methods, load_tasks
from suites.envs.vector import make_vector_env
from suites.render.frames import env_frame
from suites.render.gif import GifWriter
from suites.render.overlay import annotate
from suites.store.policies import SavedPolicy, load_policy, read_meta, saved_policies
from suites.store.runs import RunDirError, check_writable, definitions_of, read_manifest

FOLDER = "watch"  # the default place of the GIFs, in the run folder


@dataclass
class Episode:
    seed: int  # the environment seed it was reset with
    length: int = 0
    true_return: float = 0.0
    agent_return: float = 0.0
    guided: int = 0  # steps the knowledge module decided

    @property
    def knowledge_share(self) -> float:
        return self.guided / self.length


def _fixed(learner: str | None) -> bool:
    """A built-in learner that trains nothing, so saves no policy (the expert, the knowledge module)."""
    return learner in learners.names() and not learners.get(learner).saves_policy


def _learner_of(run_dir: Path, method: str) -> str | None:
    """The method's learner, from the run's manifest, else from the suite's methods."""
    try:
        for entry in read_manifest(run_dir).get("trials", {}).values():
            if isinstance(entry.get("method"), dict) and entry["method"].get("name") == method:
                return entry["method"]["learner"]
    except RunDirError:
        pass
    known = load_methods().get(method)
    return known.learner if known else None


def find_policy(run_dir: Path, setting: str, method: str, seed: int) -> Path:
    """The policy file of (setting, method, seed), or a one-line error naming what the run has."""
    metas = {path: read_meta(path) for path in saved_policies(run_dir)}
    if not metas:
        raise RunDirError(f"{run_dir}: no saved policies (no policies/*.npz: a run from before policies were "
                          "saved, or of fixed policies only)")
    settings = sorted({m["setting"]["name"] for m in metas.values()})
    if setting not in settings:
        raise RunDirError(f"no setting {setting!r} with saved policies in {run_dir}; available: {', '.join(settings)}")
    here = {path: m for path, m in metas.items() if m["setting"]["name"] == setting}
    methods = sorted({m["method"]["name"] for m in here.values()})
    if method not in methods:
        learner = _learner_of(run_dir, method)
        what = (f"method {method!r} is a fixed policy ({learner}) and saves no policy" if _fixed(learner)
                else f"no saved policy of method {method!r} in setting {setting!r}")
        raise RunDirError(f"{what}; methods with saved policies in {setting}: {', '.join(methods)}")
    seeds = {m["seed"]: path for path, m in here.items() if m["method"]["name"] == method}
    if seed not in seeds:
        raise RunDirError(f"no seed {seed} of {setting}/{method} in {run_dir}; available: "
                          f"{', '.join(str(s) for s in sorted(seeds))}")
    return seeds[seed]


def _lines(saved: SavedPolicy, k: int, episodes: int, ep: Episode, done: bool) -> list[str]:
    head = f"{saved.method} | {saved.setting} | seed {saved.seed} | episode {k + 1}/{episodes}"
    if done:
        status = f"done after {ep.length} steps: return {ep.true_return:g}"
    else:
        status = f"step {ep.length + 1}  return so far {ep.true_return:g}"
    if saved.meta["setting"].get("sparse_T"):
        status += f" (agent saw {ep.agent_return:g})"
    lines = [head, status]
    if saved.guide == "switch":
        decisions = ep.length if done else ep.length + 1
        lines.append(f"knowledge module: {ep.guided}/{decisions} decisions ({ep.guided / max(decisions, 1):.0%})")
    return lines


def _picture(saved: SavedPolicy, venv, k: int, episodes: int, ep: Episode, done: bool, by_knowledge):
    """Row k's frame with its band: before decision ``ep.length + 1``, or at the episode's end."""
    switch = saved.guide == "switch"
    decisions = ep.length if done else ep.length + 1
    return annotate(env_frame(venv, k), _lines(saved, k, episodes, ep, done),
                    share=ep.guided / max(decisions, 1) if switch else None,
                    by_knowledge=None if done or not switch else bool(by_knowledge))


def play(saved: SavedPolicy, k: int, episodes: int, frames: GifWriter) -> Episode:
    """Episode k of the policy's final checkpoint, its frames added to ``frames``.

    The whole checkpoint batch is replayed (every row decided together, as ``greedy_episodes`` does)
    until row k ends; drawing one row per replay keeps a single frame in memory."""
    meta = saved.meta
    seeds = meta["eval_seeds"]
    setting = meta["setting"]
    task = load_tasks()[meta["task"]]
    venv = make_vector_env(task, len(seeds), setting["physics"], setting["sparse_T"], setting["sparse_flush"])
    obs = venv.reset(list(seeds))
    active = np.ones(len(seeds), dtype=bool)
    ep = Episode(seed=seeds[k])
    while active[k]:
        actions, from_knowledge = saved.decide_batch(obs)
        by_knowledge = bool(np.asarray(from_knowledge)[k])
        frames.add(_picture(saved, venv, k, episodes, ep, False, by_knowledge))
        obs, reward, terminated, truncated, true = venv.step(np.asarray(actions, dtype=np.int64), active)
        ep.length += 1
        ep.guided += by_knowledge
        ep.true_return += float(true[k])
        ep.agent_return += float(reward[k])
        active &= ~(terminated | truncated)
    frames.add(_picture(saved, venv, k, episodes, ep, True, None))
    venv.close()
    return ep


def watch(run_dir: Path, setting: str, method: str, seed: int, episodes: int = 1, out: Path | None = None,
          log=print) -> Path:
    """Write the GIF of (setting, method, seed)'s saved policy playing ``episodes`` episodes; returns its path."""
    with extended(definitions_of(Path(run_dir))):  # a suite file's own tasks and methods
        return _watch(Path(run_dir), setting, method, seed, episodes, out, log)


def _watch(run_dir: Path, setting: str, method: str, seed: int, episodes: int, out: Path | None, log) -> Path:
    if not run_dir.is_dir():
        raise RunDirError(f"{run_dir}: no such run folder")
    path = find_policy(run_dir, setting, method, seed)
    saved = load_policy(path, run_dir)
    available = len(saved.meta["eval_seeds"])
    if not 1 <= episodes <= available:
        raise RunDirError(f"--episodes {episodes}: must be 1 to {available} (the final checkpoint's episodes)")
    out = Path(out) if out is not None else run_dir / FOLDER / f"{path.stem}.gif"
    check_writable(out.parent, "--out folder")
    task = load_tasks()[saved.meta["task"]]
    physics = {**task.physics, **saved.meta["setting"]["physics"]}
    frames = GifWriter(task.kind.frame_rate(physics))  # real time: CartPole 1 / tau, the PLE games' 30 fps
    for k in range(episodes):
        ep = play(saved, k, episodes, frames)
        share = f", knowledge module decided {ep.knowledge_share:.0%} of the steps" if saved.guide == "switch" else ""
        log(f"episode {k + 1} (env seed {ep.seed}): return {ep.true_return:g} in {ep.length} steps{share}")
    log(f"wrote {out} ({frames.save(out)} frames)")
    return out
