"""A published run is checkable: its report comes back byte for byte from its own records."""

import json
import shutil
from pathlib import Path

import pytest

from suites.locations import checkout_published

PUBLISHED = checkout_published()  # the repository's (tests run from a checkout)

RUNS = sorted(p for p in PUBLISHED.glob("*/records.parquet"))


def test_a_run_is_published():
    assert RUNS, "results/published/ holds no published run (python -m suites publish RUN_DIR)"


@pytest.mark.slow
@pytest.mark.parametrize("records", RUNS, ids=lambda p: p.parent.name)
def test_report_on_a_published_run_gives_back_its_claims_and_headline(records, tmp_path):
    from suites.analysis.report import make_report

    folder = records.parent
    copy = tmp_path / folder.name
    copy.mkdir()
    for name in ("records.parquet", "manifest.json", "timings.csv"):
        shutil.copy(folder / name, copy / name)
    shutil.copytree(folder / "artifacts", copy / "artifacts")
    make_report(copy, log=lambda *_: None)
    for name in ("claims.csv", "headline.md"):  # a run of no headline setting has no headline.md
        assert (copy / "report" / name).exists() == (folder / "report" / name).exists(), name
        if (folder / "report" / name).exists():
            assert (copy / "report" / name).read_bytes() == (folder / "report" / name).read_bytes(), name
    assert (folder / "report" / "claims.csv").exists()


@pytest.mark.parametrize("records", RUNS, ids=lambda p: p.parent.name)
def test_a_published_manifest_names_no_path_of_the_machine_it_ran_on(records):
    def strings(value):
        if isinstance(value, dict):
            for v in value.values():
                yield from strings(v)
        elif isinstance(value, list):
            for v in value:
                yield from strings(v)
        elif isinstance(value, str):
            yield value

    manifest = json.loads((records.parent / "manifest.json").read_text())
    assert [s for s in strings(manifest) if s.startswith("/")] == []
    assert "wall_time" not in __import__("pandas").read_parquet(records).columns


def test_only_a_finished_run_is_published(tmp_path, capsys):
    from suites import cli as suites_cli
    from suites.store.runs import RUN_FORMAT, write_manifest

    for status in ("running", "finished with failures", "interrupted"):
        write_manifest(tmp_path, {"run_format": RUN_FORMAT, "suite": {"name": "normal"}, "status": status})
        assert suites_cli.main(["publish", str(tmp_path), "--to", str(tmp_path / "out"), "--no-pages"]) == 2
        err = capsys.readouterr().err
        assert f"the run's status is {status!r}; only a finished run" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_paths_of_the_machine_are_cut_to_what_a_reader_can_use(tmp_path):
    from suites.publish import ROOT, _scrub

    run = tmp_path / "runs" / "r1"
    got = _scrub({"command": [str(ROOT / "suites" / "__main__.py"), "run", "normal", "--out", str(run)],
                  "cache_dir": str(ROOT / "results" / "cache"), "file": str(run / "trials" / "a.parquet"),
                  "other": "/opt/elsewhere/thing.toml", "n": 3, "token": "$RAY_AUTH_TOKEN_PATH"}, run)
    assert got == {"command": ["./suites/__main__.py", "run", "normal", "--out", "RUN_DIR"],
                   "cache_dir": "./results/cache", "file": "RUN_DIR/trials/a.parquet", "other": "thing.toml",
                   "n": 3, "token": "$RAY_AUTH_TOKEN_PATH"}


def test_the_readme_block_is_the_main_published_runs_headline():
    from suites.locations import checkout
    from suites.pages.results import published_runs

    main = [p for p in published_runs(PUBLISHED) if (p / "report" / "headline.md").exists()]
    readme = (checkout() / "README.md").read_text()
    block = readme.split("<!-- generated: results -->\n", 1)[1].split("<!-- end generated: results -->", 1)[0]
    headline = (main[0] / "report" / "headline.md").read_text()
    assert main and block.startswith(headline)
    rest = block[len(headline):]  # and the main result's verdict counts, from its claims.csv
    assert f"The main result, `results/published/{main[0].name}`" in rest and "among the registry's claims" in rest


def _manifest(records):
    return json.loads((records.parent / "manifest.json").read_text())


# a --partial run is not a finished one, and an adaptive run's rounds are several plans (`calibrate --check`
# says so in one line)
WHOLE = [r for r in RUNS if _manifest(r).get("status") != "partial" and not (_manifest(r).get("plan") or {}).get("adaptive")]


@pytest.mark.parametrize("records", WHOLE, ids=lambda p: p.parent.name)
def test_calibrate_check_reads_a_published_runs_block_clocks(records):
    """Its records carry no wall_time: `calibrate --check` takes the clocks from its timings.csv."""
    import pandas as pd

    from suites.execution.estimate.accuracy import estimate_vs_measured

    folder = records.parent
    out = estimate_vs_measured(folder)
    blocks = pd.read_csv(folder / "timings.csv")
    wall = round(json.loads((folder / "manifest.json").read_text())["wall_time_s"])
    assert out.splitlines()[0].startswith(f"{folder.name}: {len(blocks)} blocks on ")
    assert f"measured {blocks['seconds'].sum() / 60:.1f} (block clocks)" in out
    assert f"wall: measured {wall // 60}:{wall % 60:02d};" in out
