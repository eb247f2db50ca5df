"""The Ray Tune runner: a plan (:mod:`suites.execution.plan`) -> a run folder.

The driver takes the unfinished trials' blocks of seeds, builds the shared artifacts once
(:func:`prepare_artifacts`), then lets Ray Tune schedule one block per CPU (one torch thread each)
on a local Ray it starts, or on an existing cluster (``address``) (:func:`run_under_tune`). Each
block sends every seed's records back through Ray (:mod:`suites.execution.channel`) and the driver
alone writes the run folder; it gathers them, keeps the manifest (:mod:`suites.execution.manifest`)
and prints one progress line per finished or retried block instead of Ray's logs
(:mod:`suites.execution.progress`).
"""

from __future__ import annotations

import time
from pathlib import Path

from suites import learners
from suites.definition import plugins
from suites.definition.plugins import is_plugin
from suites.definition.registry import extended, load_tasks
from suites.execution import channel, raysession
from suites.execution.artifacts import DEMO_SEED, build_demos, build_knowledge, demo_seed, key_of
from suites.execution.estimate.cost import estimate_seconds
from suites.execution.manifest import Manifest
from suites.execution.plan import Plan, PlannedTrial, RunError, artifact_key, blocks, own_artifacts
from suites.execution.progress import Progress
from suites.execution.trial import make_spec, run_trial
from suites.locations import CACHE, RUNS
from suites.store import runs

DEFAULT_ROOT = RUNS
DEFAULT_CACHE = CACHE  # artifacts reused across runs (PPO-finetune's pre-training)


class RunInterrupted(Exception):
    """The run was stopped (Ctrl-C) with ``finished`` of its ``total`` trials finished; ``--resume`` goes on."""

    def __init__(self, run_dir: Path, finished: int, total: int):
        super().__init__(f"interrupted: {finished} of {total} trials finished")
        self.run_dir, self.finished, self.total = run_dir, finished, total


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


def cached_names(specs: list[dict]) -> list[str]:
    """The cache-folder files the blocks read (PPO-finetune's pre-trainings), by their names there."""
    tasks = load_tasks()
    return [cached(spec, tasks[spec["setting"]["task"]], seed, key_of) for spec in specs
            if not is_plugin(spec["method"]["learner"])
            and (cached := learners.get(spec["method"]["learner"]).cached) is not None for seed in spec["seeds"]]


def prepare_learners(specs: list[dict], log=print) -> None:
    """Each built-in learner's set-up in the driver, once, for the blocks that run it."""
    for name in dict.fromkeys(s["method"]["learner"] for s in specs if not is_plugin(s["method"]["learner"])):
        if (prepare := learners.get(name).prepare) is not None:
            prepare([s for s in specs if s["method"]["learner"] == name], log)


def run_under_tune(todo: list[dict], run_dir: Path, retries: int, attempt: int, log=print,
                   on_retry=lambda entry: None, cache: Path | None = None) -> None:
    """Schedule the specs on the Ray of this process, one CPU each; ``on_retry`` gets each retry
    (trial, retry number, cause) as it happens. The workers get the artifacts through the object
    store and send their records back (:mod:`suites.execution.channel`); this process writes them
    into ``run_dir`` as they come, and pre-trainings into ``cache``."""
    import ray

    cache = Path(cache or run_dir / "artifacts")
    cpus = int(ray.cluster_resources().get("CPU", 0))
    progress = Progress(todo, log, retries, on_retry, slots=cpus)
    seeds = sum(len(spec["seeds"]) for spec in todo)
    log(f"running {len(todo)} blocks ({seeds} trials) on {cpus} CPUs -> {run_dir}")
    from suites.execution.estimate import rates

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


def _fit(todo: list[dict], run_dir: Path, retries: int, attempt: int, progress: Progress, inbox, cache: Path) -> None:
    from ray import tune

    shipment = {"artifacts": channel.shipment(run_dir, cache, todo, cached_names(todo)),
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
                prepare_learners(specs, log)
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
