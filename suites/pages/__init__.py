"""The generated documentation: whole pages and marked blocks inside written pages.

``python -m suites docs`` writes them all; ``--check`` lists the ones that differ from what the code
and the data say today (``tests/test_pages.py`` fails on any). A block sits between
``<!-- generated: NAME -->`` and ``<!-- end generated: NAME -->`` in a written page, whose other
lines are prose and are left alone.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent  # the checkout
PUBLISHED = ROOT / "results" / "published"


class PageError(Exception):
    """A written page lost the markers of its generated block."""


def _cli() -> str:
    from suites.cli import build_parser
    from suites.pages.cli_reference import cli_page

    return cli_page(build_parser())


def _results() -> str:
    from suites.pages.results import results_page

    return results_page(PUBLISHED, ROOT)


def _conditions() -> str:
    from suites.pages.conditions import conditions_page

    return conditions_page(PUBLISHED, ROOT)


def _catalogue() -> str:
    from suites.definition.claims import load_claims
    from suites.pages.catalogue import catalogue

    return catalogue(load_claims())


def _rates() -> str:
    from suites.pages.results import rates_block

    return rates_block(PUBLISHED)


def _protocols() -> str:
    from suites.pages.results import protocols_block

    return protocols_block(PUBLISHED)


def _headline() -> str:
    from suites.pages.results import headline_block

    return headline_block(PUBLISHED)


PAGES = {"docs/cli.md": _cli, "docs/results.md": _results, "docs/conditions.md": _conditions}  # whole files
BLOCKS = {("docs/claims.md", "claims-catalogue"): _catalogue, ("README.md", "results"): _headline,
          ("docs/performance.md", "rates"): _rates, ("docs/choices.md", "demo-protocols"): _protocols}


def _with_block(text: str, name: str, body: str, page: str) -> str:
    begin, end = f"<!-- generated: {name} -->", f"<!-- end generated: {name} -->"
    pattern = re.compile(re.escape(begin) + r"\n.*?" + re.escape(end), re.S)
    if not pattern.search(text):
        raise PageError(f"{page}: no '{begin}' ... '{end}' markers for its generated block")
    return pattern.sub(lambda _: f"{begin}\n{body}{end}", text, count=1)


def rendered(root: Path = ROOT) -> dict[str, str]:
    """What every generated page should hold today: {path relative to the checkout: text}."""
    out = {page: make() for page, make in PAGES.items()}
    for (page, name), make in BLOCKS.items():
        text = out.get(page) or (root / page).read_text()
        out[page] = _with_block(text, name, make(), page)
    return out


def stale_pages(root: Path = ROOT) -> list[str]:
    """The generated pages whose files differ from :func:`rendered`."""
    return [page for page, text in rendered(root).items()
            if not (root / page).exists() or (root / page).read_text() != text]


def write_pages(root: Path = ROOT) -> list[str]:
    """Write the pages that changed; returns them."""
    changed = []
    for page, text in rendered(root).items():
        path = root / page
        if not path.exists() or path.read_text() != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            changed.append(page)
    return changed
