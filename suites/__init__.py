"""The RLBNK reproduction suite: tasks, settings, registry, Ray Tune runner, results, report, CLI."""

__version__ = "0.1.0"
