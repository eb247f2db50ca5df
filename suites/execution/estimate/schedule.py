"""The run as a schedule: blocks on N CPUs, in the runner's order, and how to cut pairs into blocks.

Ray Tune's FIFO scheduler starts trials in the order they were submitted, each as soon as a CPU is
free (the runner submits the blocks most expensive first, ``runner.trial_specs``). That is list
scheduling, which :func:`simulate` replays on estimated costs: its wall time (the makespan), its
lower bound max(longest block, work / N), and its critical path, the chain of blocks on the CPU
that finishes last.

:func:`split` chooses how many blocks each (setting, method) pair gets. Fewer, larger blocks do
more env steps per CPU-second (the learners are seed-batched), more, smaller ones shorten the
longest block and pack better. It tries caps on a block's cost: each pair takes the fewest blocks
whose costs stay under the cap, and the cap whose simulated schedule ends first wins.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Callable, Hashable, Sequence

TIE = 0.01  # schedules within 1% of the shortest count as equal; the one with the least work wins


@dataclass(frozen=True)
class Schedule:
    """Where and when each block runs; blocks are indexed in the order they were given."""

    cpus: int
    costs: tuple[float, ...]
    starts: tuple[float, ...]
    cpu_of: tuple[int, ...]

    @property
    def makespan(self) -> float:
        return max((s + c for s, c in zip(self.starts, self.costs)), default=0.0)

    @property
    def work(self) -> float:
        return float(sum(self.costs))

    @property
    def longest(self) -> float:
        return max(self.costs, default=0.0)

    @property
    def lower_bound(self) -> float:
        """No schedule of these blocks on these CPUs ends sooner."""
        return max(self.longest, self.work / self.cpus)

    @property
    def bound_kind(self) -> str:
        return "longest block" if self.longest >= self.work / self.cpus else "work / CPUs"

    def critical_path(self) -> list[int]:
        """The blocks, in start order, of the CPU that finishes last (the first such CPU on a tie)."""
        if not self.costs:
            return []
        last = max(range(len(self.costs)), key=lambda i: (self.starts[i] + self.costs[i], -self.cpu_of[i]))
        cpu = self.cpu_of[last]
        return sorted((i for i in range(len(self.costs)) if self.cpu_of[i] == cpu), key=lambda i: self.starts[i])


def simulate(costs: Sequence[float], cpus: int) -> Schedule:
    """List scheduling: each block, in the given order, starts on the CPU that frees first (the
    lowest-numbered one on a tie), as Tune starts a pending trial when a CPU frees."""
    if cpus < 1:
        raise ValueError(f"cpus must be >= 1, got {cpus}")
    free = [(0.0, cpu) for cpu in range(cpus)]  # a heap of (time the CPU frees, CPU)
    starts, cpu_of = [], []
    for cost in costs:
        at, cpu = heapq.heappop(free)
        starts.append(at)
        cpu_of.append(cpu)
        heapq.heappush(free, (at + float(cost), cpu))
    return Schedule(cpus, tuple(float(c) for c in costs), tuple(starts), tuple(cpu_of))


def order(costs: Sequence[float]) -> list[int]:
    """The runner's submission order: most expensive first, ties in plan order."""
    return sorted(range(len(costs)), key=lambda i: -costs[i])


def block_sizes(n: int, k: int) -> list[int]:
    """``n`` seeds in ``k`` blocks of near-equal size, in order (13 in 2: 7 + 6; ``plan.blocks``)."""
    bounds = [round(j * n / k) for j in range(k + 1)]
    return [b - a for a, b in zip(bounds, bounds[1:])]


@dataclass(frozen=True)
class Pair:
    """One (setting, method) pair to cut: ``n`` seeds in ``min_blocks`` to ``max_blocks`` blocks."""

    key: Hashable
    n: int
    min_blocks: int
    max_blocks: int


def split(pairs: Sequence[Pair], cpus: int, cost: Callable[[Hashable, int], float]) -> dict[Hashable, int]:
    """Blocks per pair that make the simulated schedule end soonest (``cost(key, size)``: seconds of a
    block of ``size`` seeds of that pair). Among schedules within :data:`TIE` of the shortest, the one
    with the least work: larger blocks, fewer CPU-seconds."""
    options = {p.key: [(k, [cost(p.key, s) for s in block_sizes(p.n, k)])
                       for k in range(p.min_blocks, p.max_blocks + 1)] for p in pairs}
    caps = sorted({max(costs) for opts in options.values() for _, costs in opts}, reverse=True)
    tried: list[tuple[float, float, dict]] = []  # (makespan, work, blocks per pair)
    shortest = math.inf
    for cap in caps:
        chosen = {key: next(((k, c) for k, c in opts if max(c) <= cap), opts[-1]) for key, opts in options.items()}
        costs = [c for _, cs in chosen.values() for c in cs]
        work = sum(costs)
        if work / cpus > shortest * (1 + TIE):
            break  # lower caps cut blocks smaller, which only adds work
        if max(costs) > shortest * (1 + TIE):
            continue
        makespan = simulate(sorted(costs, reverse=True), cpus).makespan
        shortest = min(shortest, makespan)
        tried.append((makespan, work, {key: k for key, (k, _) in chosen.items()}))
    if not tried:
        return {}
    return min((t for t in tried if t[0] <= shortest * (1 + TIE)), key=lambda t: t[1])[2]


def summary(plan: Schedule, names: Sequence[str], start_up: float, clock: Callable[[float], str],
            shown: int = 4) -> list[str]:
    """The dry-run's schedule lines: expected wall time, lower bound and ratio, critical path
    (``names``: the blocks', in the order simulated)."""
    longest = max(range(len(plan.costs)), key=lambda i: plan.costs[i])
    bound = (f"longest block {names[longest]}" if plan.bound_kind == "longest block"
             else f"work {clock(plan.work)} / {plan.cpus} CPUs")
    ratio = plan.makespan / plan.lower_bound if plan.lower_bound > 0 else 1.0
    lines = [f"schedule on {plan.cpus} CPUs (list scheduling, most expensive block first): expected "
             f"{clock(plan.makespan + start_up)} wall ({clock(plan.makespan)} of blocks + {clock(start_up)} start-up); "
             f"lower bound {clock(plan.lower_bound)} ({bound}); {ratio:.2f}x the bound"]
    path = plan.critical_path()
    if plan.bound_kind == "longest block" and plan.makespan <= plan.costs[longest] * (1 + 1e-9):
        lines.append(f"critical path: the longest block, {names[longest]} ({clock(plan.costs[longest])})")
        return lines
    steps = [f"{names[i]} ({clock(plan.costs[i])})" for i in path]
    if len(steps) > shown:
        steps = [*steps[:shown - 1], f"... {len(steps) - shown} more ...", steps[-1]]
    lines.append(f"critical path: CPU {plan.cpu_of[path[0]]}, {len(path)} blocks ending at "
                 f"{clock(plan.makespan)}: " + " -> ".join(steps))
    return lines
