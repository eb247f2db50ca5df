"""The paper's claims as data: ``suites/config/claims.toml``, one ``[[claims]]`` entry per claim of
the paper's section 5 (fields documented at the top of that file), read into :class:`Claim` by the
one validator of :mod:`suites.definition.schema`. How a claim is tested: :mod:`suites.analysis.claims`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from suites.definition.schema import DefinitionError, Place, read_fields, read_file, rule

CLAIMS_PATH = Path(__file__).resolve().parent.parent / "config" / "claims.toml"

KINDS = ("compare", "majority", "trend")
METRICS = ("jump_start", "final", "auc", "episodes_to_solved", "eval_return")
CENSORED_METRICS = ("episodes_to_solved",)
DIRECTIONS = ("greater", "less")
TESTS = ("welch", "mannwhitney_censored", "linregress")


class ClaimDefinitionError(DefinitionError, ValueError):
    """A claims file that cannot be used; the message is one line naming file, claim, field and what is allowed."""


@dataclass(frozen=True)
class Claim:
    id: str
    text: str
    kind: str = field(metadata=rule(choices=KINDS, default="compare"))
    settings: tuple[str, ...] = field(metadata=rule(read=False))  # from `setting` (compare) or `settings`
    metric: str = field(metadata=rule(choices=METRICS))
    method: str
    baseline: str
    direction: str = field(metadata=rule(choices=DIRECTIONS))
    test: str = field(metadata=rule(choices=TESTS))
    alpha: float = 0.05
    note: str = ""

    @property
    def setting(self) -> str:
        """The setting of a "compare" claim (the first of ``settings`` otherwise)."""
        return self.settings[0]


def _claim(path: Path, i: int, table, seen: set) -> Claim:
    cid = table.get("id") if isinstance(table, dict) and isinstance(table.get("id"), str) else f"#{i + 1}"
    place = Place(path, prefix=f"claim '{cid}': ", error=ClaimDefinitionError)
    if not isinstance(table, dict):
        place.fail("claims", f"each entry must be a table, got {table!r}")
    values = read_fields(Claim, place, table, extra=("setting", "settings"), given={"settings": ()})
    if not cid or cid != cid.strip() or any(c.isspace() for c in cid):
        place.fail("id", "must be a non-empty name without spaces")
    if cid in seen:
        place.fail("id", "duplicate claim id; ids must be unique")
    seen.add(cid)
    kind, metric, test = values["kind"], values["metric"], values["test"]
    alpha = values.get("alpha", 0.05)
    if not 0 < alpha < 1:
        place.fail("alpha", f"must be in (0, 1), got {alpha!r}")
    if values["method"] == values["baseline"]:
        place.fail("baseline", f"must differ from method ({values['method']!r})")

    if kind == "compare":
        if "settings" in table:
            place.fail("settings", "a compare claim names one `setting`; allowed for kind: majority, trend")
        if "setting" not in table:
            place.fail("setting", "required field is missing")
        if not isinstance(table["setting"], str):
            place.fail("setting", f"must be a string, got {table['setting']!r}")
        settings = (table["setting"],)
    else:
        if "setting" in table:
            place.fail("setting", f"a {kind} claim takes a list `settings`; `setting` is for kind: compare")
        if "settings" not in table:
            place.fail("settings", "required field is missing")
        raw = table["settings"]
        if not isinstance(raw, list) or not all(isinstance(s, str) for s in raw) or len(raw) < 2:
            place.fail("settings", f"must be a list of at least 2 setting names, got {raw!r}")
        if len(set(raw)) != len(raw):
            place.fail("settings", f"setting names must be unique, got {raw!r}")
        settings = tuple(raw)

    if kind == "trend":
        if test != "linregress":
            place.fail("test", f"{test!r} is not allowed for kind 'trend'; allowed: linregress")
        if metric in CENSORED_METRICS:
            place.fail("metric", f"{metric!r} is not allowed for kind 'trend'; allowed: "
                       f"{', '.join(m for m in METRICS if m not in CENSORED_METRICS)}")
    elif test == "linregress":
        place.fail("test", "'linregress' is only for kind 'trend'; allowed: welch, mannwhitney_censored")
    elif metric in CENSORED_METRICS and test != "mannwhitney_censored":
        place.fail("test", f"{test!r} is not allowed for censored metric {metric!r}; allowed: mannwhitney_censored")
    elif metric not in CENSORED_METRICS and test == "mannwhitney_censored":
        place.fail("test", "'mannwhitney_censored' is only for metric episodes_to_solved; allowed: welch")
    return Claim(**{**values, "settings": settings})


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
    return [_claim(path, i, t, seen) for i, t in enumerate(entries)]
