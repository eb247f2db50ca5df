"""The paper's claims as data: ``suites/config/claims.toml``, one ``[[claims]]`` entry per claim of
the paper's section 5 (fields documented at the top of that file), read into :class:`Claim` by the
one validator of :mod:`suites.definition.schema`. How a claim is tested: :mod:`suites.analysis.claims`.

A claim expands into *elements*, one elementary test each (a setting x method x baseline for
``compare``; see :meth:`Claim.elements`), and holds when at least ``at_least`` of them hold.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from suites.definition.schema import DefinitionError, Place, read_fields, read_file, rule
from suites.locations import CONFIG_DIR

CLAIMS_PATH = CONFIG_DIR / "claims.toml"

KINDS = ("compare", "level", "slope", "slope_difference", "spread")
HYPOTHESES = ("superiority", "noninferiority", "equivalence")
DIRECTIONS = ("greater", "less")
# metric -> the protocol it is measured under (the report names it per claim)
PROTOCOLS = {
    "jump_start": "training curve",
    "final": "training curve",
    "auc": "training curve",
    "episodes_to_solved": "training curve",
    "final_eval": "greedy evaluation",
    "eval_after_200": "greedy evaluation",
    "eval_return": "greedy evaluation",
}
METRICS = tuple(PROTOCOLS)
CENSORED_METRICS = ("episodes_to_solved",)
GREEDY_METRICS = tuple(m for m, p in PROTOCOLS.items() if p == "greedy evaluation")
# kinds over an ordered sequence of settings (a regression on the setting's position)
SEQUENCE_KINDS = ("slope", "slope_difference")


class ClaimDefinitionError(DefinitionError, ValueError):
    """A claims file that cannot be used; the message is one line naming file, claim, field and what is allowed."""


@dataclass(frozen=True)
class Element:
    """One elementary test of a claim: ``method`` against ``baseline`` (a method name, or the
    number ``value`` for a level claim) in ``settings`` (one setting, or the ordered sequence of
    a slope claim)."""
    kind: str
    hypothesis: str
    metric: str
    direction: str
    margin: float | None
    settings: tuple[str, ...]
    method: str
    baseline: str | None = None
    value: float | None = None

    @property
    def key(self) -> tuple:
        """Claims that share an element share its test: it counts once in a Holm family."""
        return (self.kind, self.hypothesis, self.metric, self.direction, self.margin, self.settings,
                self.method, self.baseline, self.value)

    @property
    def label(self) -> str:
        against = self.baseline if self.baseline is not None else (f"{self.value:g}" if self.value is not None else "")
        where = "->".join(self.settings) if self.kind in SEQUENCE_KINDS else self.settings[0]
        return f"{where}: {self.method}" + (f" vs {against}" if against else "")


@dataclass(frozen=True)
class Claim:
    id: str
    text: str
    section: str
    figure: str
    kind: str = field(metadata=rule(choices=KINDS, default="compare"))
    hypothesis: str = field(metadata=rule(choices=HYPOTHESES, default="superiority"))
    metric: str = field(metadata=rule(choices=METRICS))
    direction: str = field(metadata=rule(choices=DIRECTIONS, default="greater"))
    settings: tuple[str, ...] = field(metadata=rule(read=False))   # from `setting` or `settings`
    methods: tuple[str, ...] = field(metadata=rule(read=False))    # from `method` or `methods`
    baselines: tuple[str, ...] = field(metadata=rule(read=False))  # from `baseline` or `baselines`
    margin: float | None = None
    value: float | None = None
    at_least: int | None = None
    alpha: float = 0.05
    note: str = ""

    @property
    def protocol(self) -> str:
        return PROTOCOLS[self.metric]

    @property
    def family(self) -> str:
        """The Holm family: claims of one figure (the id's first part) are corrected together."""
        return self.id.split("-")[0]

    def elements(self) -> list[Element]:
        return list(self._elements)

    @cached_property
    def _elements(self) -> tuple[Element, ...]:
        common = dict(kind=self.kind, hypothesis=self.hypothesis, metric=self.metric, direction=self.direction,
                      margin=self.margin)
        if self.kind == "level":
            return tuple(Element(**common, settings=(s,), method=m, value=self.value)
                         for s in self.settings for m in self.methods)
        if self.kind == "slope":
            return tuple(Element(**common, settings=self.settings, method=m) for m in self.methods)
        if self.kind == "slope_difference":
            return tuple(Element(**common, settings=self.settings, method=m, baseline=b)
                         for m in self.methods for b in self.baselines)
        return tuple(Element(**common, settings=(s,), method=m, baseline=b)
                     for s in self.settings for m in self.methods for b in self.baselines)

    @property
    def required(self) -> int:
        """How many elements must hold for the claim to hold."""
        return self.at_least if self.at_least is not None else len(self._elements)


def _names(place: Place, table: dict, one: str, many: str, required: bool) -> tuple[str, ...]:
    if one in table and many in table:
        place.fail(many, f"give either `{one}` or `{many}`, not both")
    if one in table:
        if not isinstance(table[one], str) or not table[one]:
            place.fail(one, f"must be a non-empty string, got {table[one]!r}")
        return (table[one],)
    if many in table:
        raw = table[many]
        if not isinstance(raw, list) or not raw or not all(isinstance(s, str) and s for s in raw):
            place.fail(many, f"must be a non-empty list of names, got {raw!r}")
        if len(set(raw)) != len(raw):
            place.fail(many, f"names must be unique, got {raw!r}")
        return tuple(raw)
    if required:
        place.fail(one, f"required field is missing (or `{many}`, a list)")
    return ()


def _claim(path: Path, i: int, table, seen: set, fixed_policies: set) -> Claim:
    cid = table.get("id") if isinstance(table, dict) and isinstance(table.get("id"), str) else f"#{i + 1}"
    place = Place(path, prefix=f"claim '{cid}': ", error=ClaimDefinitionError)
    if not isinstance(table, dict):
        place.fail("claims", f"each entry must be a table, got {table!r}")
    lists = ("setting", "settings", "method", "methods", "baseline", "baselines")
    values = read_fields(Claim, place, table, extra=lists, given={"settings": (), "methods": (), "baselines": ()})
    if not cid or cid != cid.strip() or any(c.isspace() for c in cid):
        place.fail("id", "must be a non-empty name without spaces")
    if cid in seen:
        place.fail("id", "duplicate claim id; ids must be unique")
    seen.add(cid)
    kind, hypothesis, metric = values["kind"], values["hypothesis"], values["metric"]
    settings = _names(place, table, "setting", "settings", True)
    methods = _names(place, table, "method", "methods", True)
    needs_baseline = kind in ("compare", "slope_difference", "spread")
    baselines = _names(place, table, "baseline", "baselines", needs_baseline)
    if baselines and not needs_baseline:
        place.fail("baseline", f"a {kind} claim has no baseline; allowed for kind: compare, slope_difference, spread")
    if set(methods) & set(baselines):
        place.fail("baseline", f"must differ from the method(s) {list(methods)}")
    if not 0 < values["alpha"] < 1:
        place.fail("alpha", f"must be in (0, 1), got {values['alpha']!r}")
    if kind in SEQUENCE_KINDS and len(settings) < 2:
        place.fail("settings", f"a {kind} claim needs an ordered list of at least 2 settings")
    if kind == "level" and values["value"] is None:
        place.fail("value", "a level claim needs the number it is tested against (e.g. the task's solved return)")
    if kind != "level" and values["value"] is not None:
        place.fail("value", "only a level claim takes a value")
    margin = values["margin"]
    if margin is not None and not margin > 0:
        place.fail("margin", f"must be a positive number, got {margin!r}")
    if kind == "spread" and (margin is None or not margin > 1):
        place.fail("margin", f"a spread claim's margin is the factor between the standard deviations that matters, "
                   f"a number above 1 (e.g. 1.25), got {margin!r}")
    if hypothesis in ("noninferiority", "equivalence") and margin is None:
        place.fail("margin", f"a {hypothesis} claim needs a margin (in the metric's units)")
    if metric in CENSORED_METRICS:
        if kind != "compare" or hypothesis != "superiority":
            place.fail("metric", f"{metric!r} (censored: a run may never reach) is only for kind 'compare' with "
                       "hypothesis 'superiority'")
        if margin is not None:
            place.fail("margin", f"the censored metric {metric!r} is tested by ranks; it takes no margin")
    if kind in ("slope", "slope_difference", "spread") and hypothesis != "superiority":
        place.fail("hypothesis", f"{hypothesis!r} is not allowed for kind {kind!r}; allowed: superiority")
    fixed = (set(methods) | set(baselines)) & fixed_policies
    if fixed and metric not in GREEDY_METRICS:
        place.fail("metric", f"{sorted(fixed)} are fixed policies, scored by greedy evaluation; compare them on "
                   f"{', '.join(GREEDY_METRICS)}, not {metric!r}")
    claim = Claim(**{**values, "settings": settings, "methods": methods, "baselines": baselines})
    n = len(claim.elements())
    if claim.at_least is not None and not 1 <= claim.at_least <= n:
        place.fail("at_least", f"must be between 1 and the claim's {n} elementary tests, got {claim.at_least!r}")
    return claim


def _fixed_policies() -> set:
    from suites.definition.registry import load_methods

    return {name for name, m in load_methods().items() if not m.trains}


def load_claims(path: str | Path | None = None) -> list[Claim]:
    """Read and validate a claims registry (default: the shipped ``suites/config/claims.toml``).

    Raises :class:`ClaimDefinitionError` (a ``ValueError``) with a one-line message naming the
    file, the claim id (or ``#n`` for the n-th entry when it has no id), the field and what is allowed.
    """
    path = Path(path) if path is not None else CLAIMS_PATH
    data = read_file(path, ClaimDefinitionError)
    extra = sorted(set(data) - {"claims"})
    if extra:
        raise ClaimDefinitionError(f"{path}: top-level key '{extra[0]}': unknown; allowed: claims ([[claims]] entries)")
    entries = data.get("claims")
    if not isinstance(entries, list) or not entries:
        raise ClaimDefinitionError(f"{path}: field 'claims': at least one [[claims]] entry is needed")
    seen: set = set()
    fixed = _fixed_policies()
    return [_claim(path, i, t, seen, fixed) for i, t in enumerate(entries)]
