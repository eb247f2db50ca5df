"""The Ray Tune runner: a suite -> trials (setting x method x block of seeds) -> a run folder.

The driver plans the per-seed trials (:func:`plan`), groups the unfinished ones into blocks of
seeds (:func:`blocks`: the seeds of one setting and method train together in one seed-batched
learner), builds the shared artifacts once, then lets Ray Tune schedule one block per CPU (one torch
thread each) on a local Ray it starts, or on an existing cluster (``address``)
(:func:`run_under_tune`). Each block sends every seed's records back through Ray
(:mod:`suites.execution.channel`) and the driver alone writes the run folder; it gathers them, keeps
the manifest (:mod:`suites.execution.manifest`) and prints one progress line per finished or
retried block instead of Ray's logs, with an ETA from the blocks' estimated costs
(:mod:`suites.execution.cost`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from suites.definition import plugins
from suites.definition.registry import (MAX_EPISODES, MAX_SEEDS, MAX_TRIALS, Method, Setting, Suite,
                                        definitions_digest, extended, load_hyperparams, load_methods, load_tasks)
from suites.execution import channel, raysession
from suites.execution.artifacts import DEMO_SEED, build_demos, build_knowledge, demo_seed
from suites.execution.cost import estimate_seconds
from suites.execution.manifest import Manifest
from suites.execution.trial import block_id, make_spec, pretrained_name, run_trial
from suites.locations import CACHE, RUNS
from suites.store import runs
from suites.store.runs import trial_id

DEFAULT_ROOT = RUNS
DEFAULT_CACHE = CACHE  # artifacts reused across runs (PPO-finetune's pre-training)
MAX_BLOCK = 10  # seeds per block by default: throughput per core grows little beyond (benchmarks/)
# A smoke run (`--smoke`) caps what its trials spend outside the episodes (every code path still
# runs): DQfD's pre-training (default 2000 updates) and BC's fit (up to 300 epochs; 20-30 s a seed
# on 2000 pairs, before the learner's clock starts). DQfD also gets fewer episodes than the
# others: at one update per env step its 12 were the smoke's longest blocks (Catcher: 12,000 updates).
SMOKE_CAPS = {"dqfd": {"pretrain_steps": 200}, "bc": {"max_epochs": 25}}
SMOKE_DQFD_EPISODES = 4


def _at_smoke_budget(suite: Suite, method: Method, budget: int, params: dict, episodes: int | None):
    """(method, episodes, params) of a smoke trial: the suite's smoke params for PPO, the caps above,
    fixed-policy evaluations and PPO-finetune's pre-training within the budget. ``episodes``: the
    count asked for on the command line, which every learner then gets, DQfD too."""
    if method.learner in ("ppo", "ppo_finetune"):
        params.update(suite.smoke_params)
    for key, cap in SMOKE_CAPS.get(method.learner, {}).items():
        params[key] = min(params.get(key, cap), cap)
    method = dataclasses.replace(method, eval_episodes=min(method.eval_episodes, budget),
                                 pretrain_episodes=min(method.pretrain_episodes, budget))
    own = min(budget, SMOKE_DQFD_EPISODES) if not episodes and method.learner == "dqfd" else budget
    return method, own, params


LIMITS = {"seeds": "a seed's environment seeds stay apart from every other seed's below it",
          "episodes": "per trial; a seed's records are held in memory until it finishes",
          "trials": "the manifest keeps one entry per trial"}  # why each bound (suites.definition.registry)


class RunError(Exception):
    """A run that cannot start (bad arguments, unusable output folder, unreachable cluster)."""


class RunInterrupted(Exception):
    """The run was stopped (Ctrl-C) with ``finished`` of its ``total`` trials finished; ``--resume`` goes on."""

    def __init__(self, run_dir: Path, finished: int, total: int):
        super().__init__(f"interrupted: {finished} of {total} trials finished")
        self.run_dir, self.finished, self.total = run_dir, finished, total


@dataclass(frozen=True)
class PlannedTrial:
    setting: Setting
    method: Method
    seed: int
    episodes: int
    params: dict

    @property
    def id(self) -> str:
        return trial_id(self.setting.name, self.method.name, self.seed)


@dataclass(frozen=True)
class Plan:
    suite: Suite
    seeds: tuple[int, ...]
    smoke: bool
    trials: tuple[PlannedTrial, ...]
    episodes: int | None = None
    adaptive: dict | None = None  # an adaptive run's rounds (suites.execution.adaptive): its seeds grow

    def key(self) -> dict:
        """What a resumed run must agree on."""
        key = {"suite": self.suite.name, "seeds": len(self.seeds), "episodes": self.episodes, "smoke": self.smoke}
        if self.suite.definitions:  # a suite file's own tasks and methods: a resume must find them unchanged
            key["definitions"] = definitions_digest(self.suite.definitions)
        if self.adaptive is not None:
            key.update(seeds="auto", adaptive=self.adaptive)
        return key

    def describe(self, cpus: int | None = None, seeds_per_trial: int | None = None) -> str:
        """The blocks of seeds, an upper bound on env steps, and the run as a schedule on ``cpus``
        CPUs (:mod:`suites.execution.schedule`): its expected wall time, lower bound and critical path."""
        with extended(self.suite.definitions):
            return self._describe(cpus, seeds_per_trial)

    def _describe(self, cpus: int | None, seeds_per_trial: int | None) -> str:
        from suites.execution import rates, schedule

        if not self.trials:
            return f"suite {self.suite.name}: no trials to run (no setting names a method), nothing to schedule"
        tasks = load_tasks()
        cpus = cpus or os.cpu_count() or 1
        source = rates.current()
        groups = blocks(self.trials, cpus, seeds_per_trial)
        lines = [f"suite {self.suite.name}: {len(self.trials)} trials (setting x method x seed) in {len(groups)} "
                 f"blocks of seeds, seeds {list(self.seeds)}" + (" (smoke)" if self.smoke else "")]
        max_steps, costs, names = 0, [], []
        for group in groups:
            t = group[0]
            limit = tasks[t.setting.task].max_episode_steps
            episodes = t.episodes if t.method.trains else t.method.eval_episodes
            episodes += t.method.pretrain_episodes + len(t.setting.noise) * t.setting.noise_rollouts
            steps = episodes * limit * len(group)
            max_steps += steps
            costs.append(estimate_seconds(group, source, tasks))
            names.append(block_id(t.setting.name, t.method.name, [g.seed for g in group]))
            learner = "plug-in" if t.method.is_plugin else t.method.learner
            lines.append(f"  {names[-1]:<52} {learner:<12} {episodes:>6} episodes x {len(group):>2}  "
                         f"<= {steps:>11,} steps, ~{_clock(costs[-1])}")
        ranked = schedule.order(costs)  # the runner's submission order (trial_specs)
        plan_of = schedule.simulate([costs[i] for i in ranked], cpus)
        lines.append(f"at most {max_steps:,} env steps; expected about {plan_of.work / 60:.0f} CPU-minutes of blocks")
        lines += schedule.summary(plan_of, [names[i] for i in ranked], source.start_up, _clock)
        lines.append(f"rates: {source.source}")
        return "\n".join(lines)


def block_counts(groups: dict, cpus: int, seeds_per_trial: int | None = None) -> dict:
    """Blocks per (setting, method) pair. ``seeds_per_trial`` fixes the size; else the simulated
    schedule on ``cpus`` CPUs decides (:func:`suites.execution.schedule.split`): a costly pair is cut
    into smaller blocks where that ends the run sooner, at most MAX_BLOCK seeds a block (throughput
    per core grows little beyond). A plug-in trains one seed; so does DQfD where each seed has its
    own demonstrations (its replay holds one set, ``Method.batches_own_demos``)."""
    from suites.execution import schedule

    def alone(group):
        return not group[0].method.batches_seeds or (own_artifacts(group[0]) and not group[0].method.batches_own_demos)

    if seeds_per_trial:
        return {key: len(g) if alone(g) else math.ceil(len(g) / seeds_per_trial) for key, g in groups.items()}
    sizes: dict = {}
    tasks = load_tasks()

    def cost(key, size):
        if (key, size) not in sizes:
            sizes[key, size] = estimate_seconds(groups[key][:size], tasks=tasks)
        return sizes[key, size]

    pairs = [schedule.Pair(key, len(g), len(g) if alone(g) else math.ceil(len(g) / MAX_BLOCK), len(g))
             for key, g in groups.items()]
    return schedule.split(pairs, cpus, cost)


def blocks(trials, cpus: int, seeds_per_trial: int | None = None) -> list[list[PlannedTrial]]:
    """Group per-seed trials by (setting, method) into blocks of near-equal size (:func:`block_counts`
    of them), in plan order."""
    from suites.execution.schedule import block_sizes

    groups: dict[tuple[str, str], list[PlannedTrial]] = {}
    for t in trials:
        groups.setdefault((t.setting.name, t.method.name), []).append(t)
    counts = block_counts(groups, cpus, seeds_per_trial)
    out = []
    for key, group in groups.items():
        start = 0
        for size in block_sizes(len(group), counts[key]):
            out.append(group[start:start + size])
            start += size
    return out


def plan(suite: Suite, seeds: int | None = None, episodes: int | None = None, smoke: bool = False) -> Plan:
    """Resolve the trial grid; learning trials first, so the slow ones start early."""
    for name, value, limit in (("seeds", seeds, MAX_SEEDS), ("episodes", episodes, MAX_EPISODES)):
        if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
            raise RunError(f"--{name} must be a positive integer, got {value!r}")
        if value is not None and value > limit:
            raise RunError(f"--{name} {value}: at most {limit:,} ({LIMITS[name]})")
    with extended(suite.definitions):
        methods = load_methods()
    n_seeds = seeds or (suite.smoke_seeds if smoke else suite.seeds)
    n_trials = n_seeds * sum(len(setting.methods) for setting in suite.settings)
    if n_trials > MAX_TRIALS:  # before building it: the plan is linear in its trials
        raise RunError(f"suite {suite.name}: {n_trials:,} trials (settings x methods x {n_seeds} seeds), at most "
                       f"{MAX_TRIALS:,} ({LIMITS['trials']}); run fewer seeds or split the suite")
    trials = []
    for setting in suite.settings:
        budget = episodes or (min(suite.smoke_episodes, setting.episodes) if smoke else setting.episodes)
        if smoke:
            setting = dataclasses.replace(setting, noise_rollouts=min(setting.noise_rollouts,
                                                                      suite.smoke_noise_rollouts))
        for name in setting.methods:
            method = setting.method_here(methods[name])
            params = {**load_hyperparams(method.learner).get(setting.task, {}), **method.params}
            own = budget
            if smoke:
                method, own, params = _at_smoke_budget(suite, method, budget, params, episodes)
            for seed in range(n_seeds):
                trials.append(PlannedTrial(setting, method, seed, own, params))
    trials.sort(key=lambda t: not t.method.trains)
    return Plan(suite, tuple(range(n_seeds)), smoke, tuple(trials), episodes)


def new_run_dir(suite: str, out: Path | None) -> Path:
    if out is not None:
        out = Path(out)
        if out.exists() and not out.is_dir():
            raise RunError(f"--out {out}: exists and is not a folder")
        if out.exists() and any(out.iterdir()):
            raise RunError(f"--out {out}: folder is not empty (it may hold another run); choose a new or empty folder")
        return out.resolve()
    root = DEFAULT_ROOT / suite
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir, n = root / stamp, 1
    while run_dir.exists():
        n += 1
        run_dir = root / f"{stamp}-{n}"
    return run_dir.resolve()


def own_artifacts(t: PlannedTrial) -> bool:
    """Whether the trial's seed draws its own demonstrations (``demos = "per_seed"``)."""
    return t.setting.demos == "per_seed" and t.method.needs_demos


def artifact_key(t: PlannedTrial) -> tuple:
    return (t.setting.name, t.method.name, t.seed if own_artifacts(t) else None)


def prepare_artifacts(the_plan: Plan, run_dir: Path, trials=None, log=print) -> dict[tuple, tuple]:
    """Build the demonstrations and knowledge modules the trials need (default: the plan's).

    Returns {:func:`artifact_key`: (demos path or None, knowledge path or None)}; demonstrations come
    from the setting's source MDP, so a generalization setting's knowledge is never refitted in
    the target MDP.
    """
    tasks = load_tasks()
    art_dir = run_dir / "artifacts"
    art_dir.mkdir(parents=True, exist_ok=True)
    paths: dict[tuple, tuple] = {}
    for t in the_plan.trials if trials is None else trials:
        key = artifact_key(t)
        if key in paths:
            continue
        demos = knowledge = None
        if t.method.needs_demos:
            task = tasks[t.setting.task]
            demos = build_demos(task, t.setting.source_physics, art_dir, n_pairs=t.setting.demo_pairs,
                                expert=t.setting.expert, epsilon=t.setting.expert_epsilon,
                                protocol=t.setting.demo_protocol,
                                seed=demo_seed(t.seed) if own_artifacts(t) else DEMO_SEED, log=log)
            if t.method.needs_knowledge:
                knowledge = build_knowledge(task, t.method, demos, art_dir, log=log)
        paths[key] = (demos, knowledge)
    return paths


def eta_seconds(cost: dict[str, float], took: dict[str, float], running: dict[str, float], now: float,
                slots: int) -> float:
    """Seconds left: blocks' estimated costs (:mod:`suites.execution.cost`) scaled by how long the
    finished blocks took against theirs, minus what the blocks in flight have run (``running``: their
    start times), spread over ``slots`` CPUs, and no less than the longest block in flight still needs.
    Finished blocks only would count the in-flight ones' work as not done (on 2 CPUs, ETAs of twice
    the truth after the first block)."""
    estimated = sum(cost[t] for t in took)
    speed = sum(took.values()) / estimated if estimated > 0 else 1.0
    in_flight = [max(cost[t] * speed - (now - start), 0.0) for t, start in running.items()]
    queued = sum(cost[t] * speed for t in cost if t not in took and t not in running)
    return max(max(in_flight, default=0.0), (sum(in_flight) + queued) / max(slots, 1))


class _Progress:
    """Ray Tune callback printing one line per finished block, and every minute a heartbeat, with
    an ETA (:func:`eta_seconds`) that a fast or a slow machine corrects as blocks finish."""

    def __init__(self, specs: list[dict], log, retries: int, on_retry, slots: int = 1):
        from ray import tune

        class Callback(tune.Callback):
            def on_trial_start(cb, iteration, trials, trial, **info):
                self.running.setdefault(trial.config["spec"]["trial_id"], time.time())

            def on_trial_complete(cb, iteration, trials, trial, **info):
                self.finished(trial, error=False)

            def on_trial_error(cb, iteration, trials, trial, **info):
                self.finished(trial, error=True)

            def on_trial_recover(cb, iteration, trials, trial, **info):
                self.retried(trial)

            def on_step_begin(cb, iteration, trials, **info):
                self.heartbeat()

        self.callback = Callback()
        self.total, self.log, self.max_retries, self.on_retry = len(specs), log, retries, on_retry
        self.cost = {s["trial_id"]: max(s.get("estimate_s", 1.0), 1e-3) for s in specs}
        self.slots, self.running, self.took = slots, {}, {}  # start times in flight; finished blocks' seconds
        self.done = self.failed = 0
        self.retries: list[dict] = []  # which trial, which attempt, why
        self.start = self.last_line = time.time()

    def retried(self, trial) -> None:
        spec = trial.config["spec"]
        attempt = sum(r["trial"] == spec["trial_id"] for r in self.retries) + 1
        cause = failure_cause(trial.error_file)
        entry = {"trial": spec["trial_id"], "retry": attempt, "cause": cause, "at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        self.retries.append(entry)
        self.on_retry(entry)
        self.log(f"      trial {spec['trial_id']}: {cause}, retry {attempt}/{self.max_retries}")
        self.last_line = time.time()

    def finished(self, trial, error: bool) -> None:
        self.done += 1
        spec = trial.config["spec"]
        now = time.time()
        elapsed = now - self.start
        self.took[spec["trial_id"]] = now - self.running.pop(spec["trial_id"], self.start)
        if error:
            self.failed += 1
            first = next(iter(spec["members"].values()))
            what = f"FAILED (see trials/{first}.error" + (" and its block's others)" if len(spec["members"]) > 1 else ")")
        else:
            r = trial.last_result or {}
            what = (f"final return {r.get('final_return', float('nan')):7.1f} (mean of {len(spec['seeds'])}), "
                    f"{r.get('env_steps', 0):>10,} steps")
        self.log(f"[{self.done:>3}/{self.total}] {spec['trial_id']:<44} {what} | "
                 f"elapsed {_clock(elapsed)}, ETA {_clock(self.eta(now))}")
        self.last_line = now

    def eta(self, now: float) -> float:
        return eta_seconds(self.cost, self.took, self.running, now, self.slots)

    def heartbeat(self) -> None:
        now = time.time()
        if now - self.last_line > 60:
            self.log(f"      ... {self.done}/{self.total} blocks finished, elapsed {_clock(now - self.start)}, "
                     f"ETA {_clock(self.eta(now))}")
            self.last_line = now


def failure_cause(error_file: str | None) -> str:
    """One phrase for a failed attempt, from the error text Tune stored for it.

    Ray does not say which signal ended a worker; it gives the pid and an exit type.
    """
    try:
        text = Path(error_file).read_text() if error_file else ""
    except OSError:
        text = ""
    last = text.rsplit("Failure # ", 1)[-1]
    if "actor died unexpectedly" in last or "worker process has died" in last:
        pid = re.search(r"\bpid: (\d+)", last)
        exit_type = re.search(r"Worker exit type: (\w+)", last)
        return ("worker died (" + (f"pid {pid.group(1)} " if pid else "") + "killed or crashed"
                + (f", {exit_type.group(1)}" if exit_type else "") + ")")
    lines = [ln.strip() for ln in last.splitlines()[1:] if ln.strip()]
    return f"raised {lines[-1][:200]}" if lines else "failed"


def _clock(seconds: float) -> str:
    seconds = int(seconds)
    return f"{seconds // 60}:{seconds % 60:02d}"


def _trainable(config: dict, shipment: dict) -> None:
    """One block in a Tune worker: the artifacts from the object store, its outputs back on the
    driver's queue (:mod:`suites.execution.channel`); the cache folder is its own only on the
    driver's node."""
    import ray
    from ray import tune

    same_node = ray.get_runtime_context().get_node_id() == shipment["node"]
    tune.report(run_trial(config["spec"], channel.QueueOutbox(shipment["queue"]), shipment["artifacts"],
                          shared_cache=same_node))


def cluster_runtime_env(methods=()) -> dict:
    """What a cluster's workers are sent: this checkout's three packages and the top-level package of
    every plug-in learner among ``methods``, as ``py_modules``, so the nodes need only the dependencies."""
    import rlbnk_baselines
    import rlbnk
    import suites

    modules = [Path(m.__file__).parent for m in (rlbnk, rlbnk_baselines, suites)]
    for learner in dict.fromkeys(m.learner for m in methods if m.is_plugin):
        path = plugins.package_path(learner)
        if path not in modules:
            modules.append(path)
    return {"py_modules": modules, "excludes": ["__pycache__"]}


def start_ray(num_cpus: int | None, address: str | None, methods=()) -> dict:
    """Ray for this run (see :mod:`suites.execution.raysession`); on a cluster with the packages of
    :func:`cluster_runtime_env` (``methods``: the plan's, for their plug-ins)."""
    return raysession.start(num_cpus, address, cluster_runtime_env(methods) if address else None)


def trial_specs(the_plan: Plan, todo: list[list[PlannedTrial]], run_dir: Path, cache: Path, calibrate: bool,
                log=print) -> list[dict]:
    """The shared artifacts, then one spec per block of seeds, the most expensive first (so the
    longest block does not start last)."""
    artifacts = prepare_artifacts(the_plan, run_dir, [t for group in todo for t in group], log=log)
    specs = []
    for group in todo:
        t = group[0]
        own = {g.seed: artifacts[artifact_key(g)] for g in group} if own_artifacts(t) else None
        spec = make_spec(run_dir, the_plan.suite.name, t.setting, t.method, [g.seed for g in group], t.episodes,
                         t.params, *(artifacts[artifact_key(t)] if own is None else (None, None)),
                         noise_rollouts=t.setting.noise_rollouts, cache_dir=cache, calibrate=calibrate,
                         seed_artifacts=own)
        spec["estimate_s"] = estimate_seconds(group)
        if the_plan.suite.definitions:  # the user's tables, as data: the worker's load_tasks sees them
            spec["definitions"] = the_plan.suite.definitions
        specs.append(spec)
    return sorted(specs, key=lambda spec: -spec["estimate_s"])


def pretrained_names(specs: list[dict]) -> list[str]:
    """The cache's pre-trainings the blocks load (PPO-finetune's), by their names in the cache folder."""
    tasks = load_tasks()
    return [pretrained_name(spec, tasks[spec["setting"]["task"]], seed) for spec in specs
            if spec["method"]["learner"] == "ppo_finetune" for seed in spec["seeds"]]


def compile_dqfd(specs: list[dict], log=print) -> None:
    """Compile DQfD's update here once (numba; or load it from its cache) when a block runs it, before
    the local workers start: they then load it instead of each compiling it at once. (A cluster's
    nodes compile their own: the package reaches them at another path.)"""
    if not any(s["method"]["learner"] == "dqfd" and s["params"].get("backend", "numba") == "numba" for s in specs):
        return
    from rlbnk_baselines.dqfd_numba import warm_up

    began = time.perf_counter()
    warm_up()
    if time.perf_counter() - began > 5:
        log(f"compiled DQfD's update in {time.perf_counter() - began:.0f} s (numba's cache keeps it for later runs)")


def run_under_tune(todo: list[dict], run_dir: Path, retries: int, attempt: int, log=print,
                   on_retry=lambda entry: None, cache: Path | None = None) -> None:
    """Schedule the specs on the Ray of this process, one CPU each; ``on_retry`` gets each retry
    (trial, retry number, cause) as it happens. The workers get the artifacts through the object
    store and send their records back (:mod:`suites.execution.channel`); this process writes them
    into ``run_dir`` as they come, and pre-trainings into ``cache``."""
    import ray

    cache = Path(cache or run_dir / "artifacts")
    cpus = int(ray.cluster_resources().get("CPU", 0))
    progress = _Progress(todo, log, retries, on_retry, slots=cpus)
    seeds = sum(len(spec["seeds"]) for spec in todo)
    log(f"running {len(todo)} blocks ({seeds} trials) on {cpus} CPUs -> {run_dir}")
    from suites.execution import rates

    source = rates.current()
    if not source.calibrated:  # the ETA's rates are another CPU's until blocks finish and correct them
        log(f"      ETA: {source.source}")
    inbox = channel.Inbox(run_dir, cache)
    fitted = False
    try:
        _fit(todo, run_dir, retries, attempt, progress, inbox, cache)
        fitted = True
    finally:  # what finished blocks sent is all queued by now (their puts returned first): write it
        inbox.close(raise_error=fitted)


def _fit(todo: list[dict], run_dir: Path, retries: int, attempt: int, progress: _Progress, inbox, cache: Path) -> None:
    from ray import tune

    shipment = {"artifacts": channel.shipment(run_dir, cache, todo, pretrained_names(todo)),
                "queue": inbox.queue, "node": inbox.node}
    tuner = tune.Tuner(
        tune.with_resources(tune.with_parameters(_trainable, shipment=shipment), {"cpu": 1}),
        param_space={"spec": tune.grid_search(todo)},
        tune_config=tune.TuneConfig(reuse_actors=True,
                                    trial_name_creator=lambda t: t.config["spec"]["trial_id"],
                                    trial_dirname_creator=lambda t: t.config["spec"]["trial_id"]),
        run_config=tune.RunConfig(storage_path=str(run_dir / "tune"), name=f"attempt{attempt}", verbose=0,
                                  callbacks=[progress.callback],
                                  failure_config=tune.FailureConfig(max_failures=retries)),
    )
    with raysession.messages_to(run_dir / "ray-messages.log"):
        tuner.fit()


def execute(the_plan: Plan, run_dir: Path, num_cpus: int | None = None, address: str | None = None,
            log=print, retries: int = 1, resume: bool = False,
            cache_dir: Path | None = None, calibrate: bool = False,
            seeds_per_trial: int | None = None) -> tuple[Path, list[str]]:
    """Run every trial of the plan; returns the run folder and the ids of failed trials.

    The trials run in blocks of seeds (``seeds_per_trial``, default :func:`block_size` from the plan
    and the CPUs). ``resume``: ``run_dir`` holds an interrupted run of the same plan; finished trials
    (their record files exist) are kept, the others run again, regrouped into blocks (a seed's
    records do not depend on its block). A failing block is retried ``retries`` times before its
    unfinished seeds count as failed; the other blocks go on either way. ``calibrate``: time the
    calibration workload beside each block (the gate's speed check). A suite file's own tasks and
    methods (``Suite.definitions``) are in effect throughout, and sent to every trial. Ctrl-C
    (``KeyboardInterrupt``) marks the manifest ``interrupted`` and raises :class:`RunInterrupted`.
    """
    with extended(the_plan.suite.definitions):
        return _execute(the_plan, run_dir, num_cpus, address, log, retries, resume, cache_dir, calibrate,
                        seeds_per_trial)


def _execute(the_plan: Plan, run_dir: Path, num_cpus: int | None, address: str | None, log, retries: int,
             resume: bool, cache_dir: Path | None, calibrate: bool,
             seeds_per_trial: int | None) -> tuple[Path, list[str]]:
    if num_cpus is not None and num_cpus < 1:
        raise RunError(f"--num-cpus must be a positive integer, got {num_cpus}")
    if retries < 0:
        raise RunError(f"--retries must be >= 0, got {retries}")
    if seeds_per_trial is not None and (isinstance(seeds_per_trial, bool) or not isinstance(seeds_per_trial, int)
                                        or seeds_per_trial < 1):
        raise RunError(f"--seeds-per-trial must be a positive integer, got {seeds_per_trial!r}")
    cache = Path(cache_dir or DEFAULT_CACHE).resolve()
    manifest = Manifest.resume(run_dir, the_plan, RunError) if resume else None
    runs.check_writable(run_dir, "run folder")  # before Ray starts: a refused run leaves nothing
    runs.check_writable(cache, "cache folder (--cache-dir)")
    log(f"suite {the_plan.suite.name}: {len(the_plan.trials)} trials -> {run_dir}")
    methods = {t.method.name: t.method for t in the_plan.trials}.values()
    ray_session = start_ray(num_cpus, address, methods)  # an unreachable cluster fails here, before anything is written
    import ray

    try:
        manifest = manifest or Manifest.begin(run_dir, the_plan)
        manifest.running(ray_session)
        cpus = int(ray.cluster_resources().get("CPU", 1)) or 1
        done_before = runs.finished_trials(run_dir)
        todo = blocks([t for t in the_plan.trials if t.id not in done_before], cpus, seeds_per_trial)
        specs = trial_specs(the_plan, todo, run_dir, cache, calibrate, log)
        manifest.planned(the_plan, specs, cache)
        if resume:
            for folder in ("trials", "policies"):  # a killed driver's half-written files (it alone writes there)
                runs.remove_temporaries(run_dir / folder)
            manifest.resumed(done_before, [t.id for group in todo for t in group])
            log(f"resuming: {len(done_before)} finished trials kept, {sum(map(len, todo))} to run")
        if specs:
            if address is None:
                compile_dqfd(specs, log)
            run_under_tune(specs, run_dir, retries, manifest.resumes, log, on_retry=manifest.retried, cache=cache)
    except KeyboardInterrupt:  # Ctrl-C: not a failure; the seeds with records are kept for --resume
        if manifest is None:
            raise
        interrupted = True
    else:
        interrupted = False
    finally:
        ray.shutdown()
    if interrupted:
        finished = len(runs.finished_trials(run_dir) & {t.id for t in the_plan.trials})
        manifest.interrupted()
        raise RunInterrupted(run_dir, finished, len(the_plan.trials))
    frame = runs.combine(run_dir)
    return run_dir, manifest.finish(len(frame))
