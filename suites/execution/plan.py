"""The plan of a run: a suite -> per-seed trials (setting x method x seed) -> blocks of seeds.

:func:`plan` resolves the trial grid (budgets, hyperparameters, a smoke run's caps);
:func:`blocks` groups the seeds of one setting and method into blocks that train together in one
seed-batched learner, sized by the simulated schedule (:mod:`suites.execution.estimate.schedule`);
:meth:`Plan.describe` is the dry-run. The runner (:mod:`suites.execution.runner`) executes a plan.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

from suites.definition.registry import (MAX_EPISODES, MAX_SEEDS, MAX_TRIALS, Method, Setting, Suite,
                                        definitions_digest, extended, load_hyperparams, load_methods, load_tasks)
from suites.execution.estimate.cost import estimate_seconds
from suites.execution.progress import clock
from suites.execution.trial import block_id
from suites.store.runs import trial_id

MAX_BLOCK = 10  # seeds per block by default: throughput per core grows little beyond (benchmarks/)


def _at_smoke_budget(suite: Suite, method: Method, budget: int, params: dict, episodes: int | None):
    """(method, episodes, params) of a smoke trial: the suite's smoke params for PPO, each learner's
    caps (what its trials spend outside the episodes: ``Learner.smoke_caps``), fixed-policy evaluations and PPO-finetune's pre-training within the budget. ``episodes``: the
    count asked for on the command line, which every learner then gets, DQfD too."""
    learner = method.kind  # None for a plug-in
    if learner is not None and learner.smoke_params:
        params.update(suite.smoke_params)
    for key, cap in (learner.smoke_caps if learner is not None else {}).items():
        params[key] = min(params.get(key, cap), cap)
    method = dataclasses.replace(method, eval_episodes=min(method.eval_episodes, budget),
                                 pretrain_episodes=min(method.pretrain_episodes, budget))
    smoke = learner.smoke_episodes if learner is not None else None
    own = min(budget, smoke) if not episodes and smoke else budget
    return method, own, params


LIMITS = {"seeds": "a seed's environment seeds stay apart from every other seed's below it",
          "episodes": "per trial; a seed's records are held in memory until it finishes",
          "trials": "the manifest keeps one entry per trial"}  # why each bound (suites.definition.registry)


class RunError(Exception):
    """A run that cannot start (bad arguments, unusable output folder, unreachable cluster)."""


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
        CPUs (:mod:`suites.execution.estimate.schedule`): its expected wall time, lower bound and critical path."""
        with extended(self.suite.definitions):
            return self._describe(cpus, seeds_per_trial)

    def _describe(self, cpus: int | None, seeds_per_trial: int | None) -> str:
        from suites.execution.estimate import rates, schedule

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
                         f"<= {steps:>11,} steps, ~{clock(costs[-1])}")
        ranked = schedule.order(costs)  # the runner's submission order (trial_specs)
        plan_of = schedule.simulate([costs[i] for i in ranked], cpus)
        lines.append(f"at most {max_steps:,} env steps; expected about {plan_of.work / 60:.0f} CPU-minutes of blocks")
        lines += schedule.summary(plan_of, [names[i] for i in ranked], source.start_up, clock)
        lines.append(f"rates: {source.source}")
        return "\n".join(lines)


def block_counts(groups: dict, cpus: int, seeds_per_trial: int | None = None) -> dict:
    """Blocks per (setting, method) pair. ``seeds_per_trial`` fixes the size; else the simulated
    schedule on ``cpus`` CPUs decides (:func:`suites.execution.estimate.schedule.split`): a costly pair is cut
    into smaller blocks where that ends the run sooner, at most MAX_BLOCK seeds a block (throughput
    per core grows little beyond). A plug-in trains one seed; so does DQfD where each seed has its
    own demonstrations (its replay holds one set, ``Method.batches_own_demos``)."""
    from suites.execution.estimate import schedule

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
    from suites.execution.estimate.schedule import block_sizes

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


def own_artifacts(t: PlannedTrial) -> bool:
    """Whether the trial's seed draws its own demonstrations (``demos = "per_seed"``)."""
    return t.setting.demos == "per_seed" and t.method.needs_demos


def artifact_key(t: PlannedTrial) -> tuple:
    return (t.setting.name, t.method.name, t.seed if own_artifacts(t) else None)
