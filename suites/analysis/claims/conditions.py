"""What a verdict rests on: the choices the paper leaves silent, as the run made them.

A claim's verdict holds for the run's demonstrations (protocol, expert, pairs), its episode limit
(CartPole-v1's 500 steps or the authors' v0 200), its training budget and, for a knowledge-using
method, the network's estimator, the thresholds' source and Lambda (docs/choices.md). ``claims.csv``
carries them per test (``conditions``); the report lists them per setting.
"""

from __future__ import annotations


def demo_protocol_of(setting: dict, task) -> str:
    """The demonstration protocol a setting of a run's manifest ran with."""
    # absent: a run from before protocols (the greedy expert); None: the task's default (later runs resolve it)
    return setting.get("demo_protocol") or (task.demo_protocol if "demo_protocol" in setting else "greedy")


def setting_conditions(setting: dict, task) -> dict[str, str]:
    """The silent choices of one setting of a run's manifest (``task``: its registry Task)."""
    protocol = demo_protocol_of(setting, task)
    demos = f"{protocol}, {setting.get('expert') or task.expert} expert, {setting.get('demo_pairs') or task.demo_pairs} pairs"
    if setting.get("expert_epsilon"):
        demos += f", epsilon {setting['expert_epsilon']:g}"
    if setting.get("demos") == "per_seed":
        demos += ", one set per seed"
    return {"demonstrations": demos, "episode limit": f"{task.max_episode_steps} steps",
            "budget": f"{setting.get('episodes')} episodes"}


def method_conditions(method) -> str:
    """A knowledge-using method's own silent choices ('' for the others)."""
    if not method.needs_knowledge:
        return ""
    return f"{method.estimator} estimator, {method.thresholds} thresholds, Lambda {method.threshold:g}"


def conditions(settings: list[str], names: list[str], manifest: dict, tasks: dict, methods: dict) -> str:
    """One line for a test over ``settings`` between the methods ``names``: what its verdict rests on.
    Demonstrations count only where one of the methods uses them."""
    by_name = {s["name"]: s for s in manifest["suite"]["settings"]}
    used = [methods[n] for n in names if n in methods]
    parts = []
    for name in settings:
        s = by_name.get(name)
        if s is None:
            continue
        c = setting_conditions(s, tasks[s["task"]])
        if not any(m.needs_demos for m in used):
            c.pop("demonstrations")
        parts.append(f"{name}: " + "; ".join(f"{k} {v}" for k, v in c.items()))
    knowledge = sorted({f"{m.name}: {method_conditions(m)}" for m in used if method_conditions(m)})
    return " | ".join(dict.fromkeys(parts)) + ("; " + "; ".join(knowledge) if knowledge else "")
