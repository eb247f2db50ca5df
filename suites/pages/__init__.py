"""The generated documentation: whole pages and marked blocks inside written pages.

``python -m suites docs`` writes them all; ``--check`` lists the ones that differ from what the code
and the data say today (``tests/test_pages.py`` fails on any). A block sits between
``<!-- generated: NAME -->`` and ``<!-- end generated: NAME -->`` in a written page, whose other
lines are prose and are left alone.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from suites.locations import MEASURED_DIR, checkout, checkout_published


class PageError(Exception):
    """A written page lost the markers of its generated block, or there is no checkout to write to."""


def _root() -> Path:
    root = checkout()
    if root is None:
        raise PageError("the generated pages are a checkout's docs/ and README: run `suites docs` in a git "
                        "checkout of the suite (an installed copy has none)")
    return root


def _published() -> Path:
    _root()  # one line where there is no checkout
    return checkout_published()


def _cli(parser: argparse.ArgumentParser) -> str:
    from suites.pages.cli_reference import cli_page

    return cli_page(parser)


def _results() -> str:
    from suites.pages.results import results_page

    return results_page(_published(), _root())


def _conditions() -> str:
    from suites.pages.conditions import conditions_page

    return conditions_page(_published(), _root())


def _catalogue() -> str:
    from suites.definition.claims import load_claims
    from suites.pages.catalogue import catalogue

    return catalogue(load_claims())


def _rates() -> str:
    from suites.pages.results import rates_block

    return rates_block(_published())


def _protocols() -> str:
    from suites.pages.results import protocols_block

    return protocols_block(_published())


def _headline() -> str:
    from suites.pages.results import headline_block

    return headline_block(_published())


PAGES = {"docs/cli.md": _cli, "docs/results.md": _results, "docs/conditions.md": _conditions}  # whole files
BLOCKS = {("docs/claims.md", "claims-catalogue"): _catalogue, ("README.md", "results"): _headline,
          ("docs/performance.md", "rates"): _rates, ("docs/choices.md", "demo-protocols"): _protocols}


def _with_block(text: str, name: str, body: str, page: str) -> str:
    begin, end = f"<!-- generated: {name} -->", f"<!-- end generated: {name} -->"
    pattern = re.compile(re.escape(begin) + r"\n.*?" + re.escape(end), re.S)
    if not pattern.search(text):
        raise PageError(f"{page}: no '{begin}' ... '{end}' markers for its generated block")
    return pattern.sub(lambda _: f"{begin}\n{body}{end}", text, count=1)


def rendered(parser: argparse.ArgumentParser, root: Path | None = None) -> dict[str, str]:
    """What every generated page should hold today: {path relative to the checkout: text}; ``parser``:
    the command line's (``suites.cli.build_parser()``), for docs/cli.md. The package's measured data
    (:mod:`suites.pages.measured`) counts as pages too: it is written from the same published runs."""
    from suites.pages.measured import measured_files

    root = root or _root()
    out = {page: make(parser) if make is _cli else make() for page, make in PAGES.items()}
    for (page, name), make in BLOCKS.items():
        text = out.get(page) or (root / page).read_text()
        out[page] = _with_block(text, name, make(), page)
    here = MEASURED_DIR.relative_to(root)  # the package of this checkout
    out.update({str(here / name): text for name, text in measured_files(_published()).items()})
    return out


def stale_pages(parser: argparse.ArgumentParser, root: Path | None = None) -> list[str]:
    """The generated pages whose files differ from :func:`rendered`, and package data files no longer generated."""
    root = root or _root()
    pages = rendered(parser, root)
    stale = [page for page, text in pages.items() if not (root / page).exists() or (root / page).read_text() != text]
    return stale + [str(p.relative_to(root)) for p in _measured_leftovers(root, pages)]


def write_pages(parser: argparse.ArgumentParser, root: Path | None = None) -> list[str]:
    """Write the pages that changed (and remove measured files no published run gives now); returns
    one line per file, "wrote PAGE" or "removed FILE"."""
    root = root or _root()
    pages = rendered(parser, root)
    changed = []
    for page, text in pages.items():
        path = root / page
        if not path.exists() or path.read_text() != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            changed.append(f"wrote {page}")
    for path in _measured_leftovers(root, pages):
        path.unlink()
        changed.append(f"removed {path.relative_to(root)}")
    return changed


def _measured_leftovers(root: Path, pages: dict[str, str]) -> list[Path]:
    return sorted(p for p in MEASURED_DIR.rglob("*") if p.is_file() and p.suffix == ".csv"
                  and str(p.relative_to(root)) not in pages)
