"""Every generated page is what its command writes today (python -m suites docs)."""

import pytest

from suites.pages import PageError, _with_block, stale_pages


def test_every_generated_page_is_up_to_date():
    from suites.cli import build_parser

    assert stale_pages(build_parser()) == [], "run `python -m suites docs` and commit what it writes"


def test_the_package_carries_the_published_measurements():
    """An installed copy estimates and validates from the published runs (suites/measured/)."""
    from suites.analysis.claims.suite_data import published_tables
    from suites.execution.estimate import rates
    from suites.locations import checkout_published

    measured = rates.measured_timings()
    assert set(measured["run"]) == {p.parent.name for p in checkout_published().glob("*/timings.csv")}
    assert len(measured) == len(rates.published_timings(checkout_published()))
    tables = published_tables()
    assert tables and all(name.split(" (")[0] in ("normal", "sparse_reward", "generalization", "noise", "other settings")
                          for name in tables)


def test_the_cli_page_has_every_command_and_option():
    from suites.cli import build_parser
    from suites.pages.cli_reference import cli_page

    page = cli_page(build_parser())
    for command in ("run", "report", "publish", "docs", "validate-stats", "watch", "evaluate"):
        assert f"\n## {command}\n" in page
    assert "`--seeds-per-trial S`" in page and "`--max-seeds MAX_SEEDS`" in page


def test_a_block_replaces_only_its_marked_lines():
    text = "prose\n<!-- generated: x -->\nold\n<!-- end generated: x -->\nmore prose\n"
    assert _with_block(text, "x", "new\n", "p.md") == ("prose\n<!-- generated: x -->\nnew\n"
                                                        "<!-- end generated: x -->\nmore prose\n")
    with pytest.raises(PageError, match="p.md: no '<!-- generated: y -->'"):
        _with_block(text, "y", "new\n", "p.md")


def test_a_published_run_that_no_claim_covers_still_has_its_results_section():
    import pandas as pd

    from suites.pages.results import _claims_table

    uncovered = pd.DataFrame({"id": ["fig7-a", "fig7-b"], "claim_verdict": ["not run", "not run"],
                              "detail": ["the run lacks setting cartpole", "the run lacks setting catcher"]})
    assert _claims_table(uncovered) == ["No claim of the paper covers this run's settings."]
