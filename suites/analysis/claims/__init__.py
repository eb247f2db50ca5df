"""The verdicts of the paper's claims (:mod:`suites.definition.claims`) on our runs.

- :mod:`.evaluators`: one evaluator per claim kind (the statistics of one elementary test);
- :mod:`.hypotheses`: p-values for and against a claim from the hypothesis it states;
- :mod:`.verdict`: the one place verdicts are decided;
- :mod:`.evaluate`: Holm families, one look or the looks of an adaptive run;
- :mod:`.spending`: alpha spending over looks;
- :mod:`.results`: the typed results; :mod:`.render`: tables.
"""

from suites.analysis.claims.evaluate import evaluate_claims, sequential_claims, undecided
from suites.analysis.claims.render import results_frame, verdict_markdown
from suites.analysis.claims.results import VERDICTS, ClaimResult, ElementResult

__all__ = ["evaluate_claims", "sequential_claims", "undecided", "results_frame", "verdict_markdown", "VERDICTS",
           "ClaimResult", "ElementResult"]
