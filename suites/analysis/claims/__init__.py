"""The verdicts of the paper's claims (:mod:`suites.definition.claims`) on our runs.

- :mod:`.evaluators`: one evaluator per claim kind (the statistics of one elementary test);
- :mod:`.hypotheses`: p-values for and against a claim from the hypothesis it states;
- :mod:`.verdict`: the one place verdicts are decided;
- :mod:`.evaluate`: Holm families, one look or the looks of an adaptive run;
- :mod:`.spending`: alpha spending over looks;
- :mod:`.results`: the typed results; :mod:`.render`: tables.
"""

from importlib import import_module

# Loaded on first use (PEP 562): the statistics import scipy.stats, seconds per process, and the
# command line needs only this package's error types to start.
_HOME = {"evaluate_claims": "evaluate", "sequential_claims": "evaluate", "undecided": "evaluate",
         "results_frame": "render", "verdict_markdown": "render",
         "VERDICTS": "results", "ClaimResult": "results", "ElementResult": "results"}

__all__ = list(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_HOME[name]}"), name)
