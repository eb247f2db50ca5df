"""The command line as a user meets it; the smoke run starts a real local Ray."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parent.parent
E2E = str(ROOT / "tests" / "data" / "e2e.toml")  # a method of each kind on CartPole, 4 arms


def cli(*args, cwd=None, timeout=600):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "suites", *args], cwd=cwd or ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_list():
    out = cli("list")
    assert out.returncode == 0, out.stderr
    assert "normal:" in out.stdout and "rlbnk_switch" in out.stdout


def test_dry_run_prints_the_grid_and_writes_nothing(tmp_path):
    out = cli("run", "normal", "--dry-run", "--seeds", "2", "--num-cpus", "2", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "cartpole__rlbnk_switch__seeds0-1" in out.stdout and "env steps" in out.stdout
    assert "48 trials (setting x method x seed) in 24 blocks" in out.stdout and "schedule on 2 CPUs" in out.stdout
    assert "lower bound" in out.stdout and "critical path" in out.stdout
    one = cli("run", "normal", "--dry-run", "--seeds", "2", "--seeds-per-trial", "1", cwd=tmp_path)
    assert "in 48 blocks" in one.stdout and "cartpole__rlbnk_switch__seeds1 " in one.stdout
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args,needle", [
    (["run", "nosuch"], "unknown suite 'nosuch'; available: "),
    (["run", "normal", "--seeds", "0"], "must be a positive integer"),
    (["run", "normal", "--episodes", "1.5"], "must be a positive integer"),
    (["run", "normal", "--seeds", "many"], "must be a positive integer or 'auto'"),
    (["run", "normal", "--seeds", "auto", "--max-seeds", "1"], "must be at least 2"),
    (["report", "no/such/dir"], "no such run folder"),
])
def test_bad_input_is_one_line_and_exit_2(args, needle, tmp_path):
    out = cli(*args, cwd=tmp_path)
    assert out.returncode == 2
    assert needle in out.stderr
    assert "Traceback" not in out.stderr
    assert list(tmp_path.iterdir()) == []


def unwritable(tmp_path) -> list[Path]:
    """Folders no one can create: on a virtual file system, under a read-only one (root included),
    and under a regular file."""
    (tmp_path / "a-file").write_text("")
    return [Path("/proc/rlbnk-suite-test/run"), Path("/sys/rlbnk-suite-test-run"), tmp_path / "a-file" / "run"]


def assert_one_line_exit_2(out, needle: str):
    assert out.returncode == 2, out.stdout + out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("where", range(3))
def test_a_run_folder_that_cannot_be_created_is_one_line(where, tmp_path):
    bad = unwritable(tmp_path)[where]
    out = cli("run", "normal", "--smoke", "--out", str(bad), "--num-cpus", "1", cwd=tmp_path)
    assert_one_line_exit_2(out, f"run folder {bad}")
    assert not bad.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


@pytest.mark.parametrize("where", range(3))
def test_a_cache_folder_that_cannot_be_created_is_one_line(where, tmp_path):
    bad = unwritable(tmp_path)[where]
    out = cli("run", "normal", "--smoke", "--out", str(tmp_path / "run"), "--cache-dir", str(bad), cwd=tmp_path)
    assert_one_line_exit_2(out, f"cache folder (--cache-dir) {bad}")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("where", range(3))
def test_a_leaderboard_folder_that_cannot_be_created_is_one_line(where, tmp_path):
    bad = unwritable(tmp_path)[where]
    (tmp_path / "run").mkdir()
    out = cli("leaderboard", str(tmp_path / "run"), "--out", str(bad), cwd=tmp_path)
    assert_one_line_exit_2(out, f"--out {bad}")
    assert list((tmp_path / "run").iterdir()) == []


def test_a_run_folder_whose_report_cannot_be_written_is_one_line(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "report").write_text("a file where the report folder goes")
    out = cli("report", str(run), cwd=tmp_path)
    assert_one_line_exit_2(out, f"report folder {run / 'report'}")


def test_an_invalid_claims_file_is_one_line_and_writes_nothing(tmp_path, monkeypatch, capsys):
    from suites import cli as suites_cli
    from suites.definition import claims
    from suites.store.runs import COLUMNS, RUN_FORMAT, write_manifest

    run = tmp_path / "run"
    write_manifest(run, {"run_format": RUN_FORMAT, "suite": {"name": "normal", "settings": []}})
    pd.DataFrame(columns=COLUMNS).to_parquet(run / "records.parquet")
    bad = tmp_path / "claims.toml"
    bad.write_text('[[claims]]\nid = "x"\ntext = "t"\nmetric = "speed"\n')
    monkeypatch.setattr(claims, "CLAIMS_PATH", bad)
    assert suites_cli.main(["report", str(run)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{bad}: claim 'x': field " in err
    assert not (run / "report").exists()


def test_report_takes_several_run_folders_and_checks_them_all_first(tmp_path, monkeypatch):
    """`report A B` makes both reports; a folder whose report cannot be written stops it before any."""
    from suites import cli as suites_cli
    from suites.analysis import report
    from suites.store.runs import COLUMNS, RUN_FORMAT, write_manifest

    made = []
    monkeypatch.setattr(report, "make_report", lambda run_dir, **_: made.append(run_dir))
    folders = [tmp_path / name for name in ("a", "b")]
    for run in folders:
        write_manifest(run, {"run_format": RUN_FORMAT, "suite": {"name": "normal", "settings": []}})
        pd.DataFrame(columns=COLUMNS).to_parquet(run / "records.parquet")
    assert suites_cli.main(["report", *map(str, folders)]) == 0
    assert made == folders
    made.clear()
    (folders[1] / "report").write_text("a file where the report folder goes")
    assert suites_cli.main(["report", *map(str, folders)]) == 2
    assert made == []


def test_output_folder_holding_another_run_is_refused(tmp_path):
    (tmp_path / "manifest.json").write_text("{}")
    out = cli("run", "normal", "--smoke", "--out", str(tmp_path))
    assert out.returncode == 2 and "not empty" in out.stderr


@pytest.mark.slow
def test_adaptive_seeds_end_to_end(tmp_path):
    """--seeds auto on a real local Ray: rounds of seeds, the report names the rounds, resume is a no-op."""
    run_dir = tmp_path / "run"
    args = ["run", E2E, "--smoke", "--seeds", "auto", "--round-seeds", "2", "--max-seeds", "4", "--num-cpus", "2"]
    dry = cli(*args, "--dry-run")
    assert dry.returncode == 0 and "rounds at [2, 4] seeds (pocock alpha spending)" in dry.stdout, dry.stderr
    out = cli(*args, "--out", str(run_dir))
    assert out.returncode == 0, out.stdout + out.stderr
    assert "round 1/2: 4 arms at 2 seeds, 8 trials to run" in out.stdout
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["plan"]["seeds"] == "auto" and manifest["adaptive"]["looks"] == [2, 4]
    rounds = manifest["adaptive"]["rounds"]
    records = pd.read_parquet(run_dir / "records.parquet")
    for r in rounds:  # every arm a round ran has that round's seeds
        for arm in r["arms"]:
            setting, method = arm.split("/")
            got = records[(records["setting"] == setting) & (records["method"] == method)]["seed"]
            assert set(got) >= set(range(r["seeds"])), arm
    report = (run_dir / "report" / "report.md").read_text()
    assert "pocock-type spending function" in report and "| decided |" in report
    again = cli("run", E2E, "--resume", str(run_dir), "--num-cpus", "2", "--no-report")
    assert again.returncode == 0, again.stdout + again.stderr
    assert "round 1/2: 4 arms at 2 seeds, 0 trials to run" in again.stdout


def test_unreachable_cluster_is_one_line_and_writes_nothing(tmp_path):
    out = cli("run", "normal", "--smoke", "--address", "127.0.0.1:1", "--out", str(tmp_path / "run"))
    assert out.returncode == 2, out.stderr
    assert "--address 127.0.0.1:1: cannot connect" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "run").exists()


def test_resume_of_a_folder_without_a_run(tmp_path):
    out = cli("run", "normal", "--resume", str(tmp_path))
    assert out.returncode == 2 and "no manifest.json" in out.stderr


def test_resume_with_a_corrupt_demonstration_file(tmp_path):
    from suites.definition.registry import load_suite
    from suites.execution.plan import plan
    from suites.execution.runner import prepare_artifacts
    from suites.store.runs import RUN_FORMAT, write_manifest

    the_plan = plan(load_suite("normal"), smoke=True)
    prepare_artifacts(the_plan, tmp_path, log=lambda *_: None)
    write_manifest(tmp_path, {"run_format": RUN_FORMAT, "plan": the_plan.key()})
    demo = next((tmp_path / "artifacts").glob("demos-*.npz"))
    demo.write_bytes(demo.read_bytes()[:100])
    out = cli("run", "normal", "--smoke", "--resume", str(tmp_path), "--num-cpus", "1")
    assert out.returncode == 2, out.stdout + out.stderr
    assert demo.name in out.stderr and "truncated or corrupt" in out.stderr


def test_resume_with_a_corrupt_knowledge_module(tmp_path):
    from suites.definition.registry import load_suite
    from suites.execution.plan import plan
    from suites.execution.runner import prepare_artifacts
    from suites.store.runs import RUN_FORMAT, write_manifest

    the_plan = plan(load_suite("normal"), smoke=True)
    prepare_artifacts(the_plan, tmp_path, log=lambda *_: None)
    write_manifest(tmp_path, {"run_format": RUN_FORMAT, "plan": the_plan.key()})
    module = next((tmp_path / "artifacts").glob("knowledge-*.json"))
    module.write_text('{"module": ')
    out = cli("run", "normal", "--smoke", "--resume", str(tmp_path), "--num-cpus", "1")
    assert out.returncode == 2, out.stdout + out.stderr
    assert module.name in out.stderr and "not a readable knowledge module" in out.stderr


@pytest.mark.slow
@pytest.mark.xdist_group("install")
def test_smoke_run_of_every_suite_end_to_end(installed, tmp_path):
    """`all` includes every suite of the paper's settings: each setting of each runs at a tiny budget
    (the studies beyond the paper have smoke tests of their own), through the installed package from a
    folder outside the checkout (tests/installed.py), as a user runs it. The one run then serves what a
    user does next: its files, the report again from the records, the leaderboard, publishing (a
    published report re-made from its records alone: tests/test_published.py)."""
    from suites.definition.registry import DEFS_DIR, list_suites, load_suite, read_file

    included = read_file(DEFS_DIR / "all.toml")["include"]
    assert set(list_suites()) - set(included) - {"all"} == set(BEYOND_THE_PAPER)
    mask = os.umask(0o022)  # the run inherits it, as from a user's shell
    try:
        out = installed.suites("run", "all", "--smoke", "--num-cpus", "2", timeout=1800)
    finally:
        os.umask(mask)
    assert out.returncode == 0, out.stdout + out.stderr
    runs = list((installed.work / "results" / "runs" / "all").iterdir())  # no --out: under the working folder
    assert len(runs) == 1 and f"done: {runs[0]}" in out.stdout
    run_dir = runs[0]
    assert "warning: no requirements.lock" in out.stdout + out.stderr  # an installed copy says what it cannot check
    written = [run_dir / "records.parquet", run_dir / "manifest.json",
               *(p for d in ("trials", "policies", "artifacts", "report") for p in (run_dir / d).iterdir())]
    assert {p.relative_to(run_dir).as_posix(): oct(p.stat().st_mode & 0o777) for p in written
            if p.stat().st_mode & 0o777 != 0o644} == {}  # what a plain open() gives under umask 022
    assert "[  1/" in out.stdout and "ETA" in out.stdout  # progress lines, not Ray's logs
    records = pd.read_parquet(run_dir / "records.parquet")
    for name in included:
        for setting in load_suite(name).settings:
            got = records[records["setting"] == setting.name]
            assert set(got["method"]) == set(setting.methods), (name, setting.name)
            for phi in setting.noise:
                assert (records["setting"] == setting.noise_setting(phi)).any()
    assert len(pd.read_csv(run_dir / "records.csv")) == len(records)
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["status"] == "finished" and manifest["failed_trials"] == []
    assert manifest["packages"]["torch"].startswith("2.13")
    assert manifest["git"] == {"commit": None, "dirty": None}  # not a checkout
    assert all(len(h) == 64 for h in manifest["demonstrations"].values())
    report = run_dir / "report"
    assert {"fig_normal.png", "fig_sparse_reward.png", "fig_generalization.png", "fig_noise.png",
            "claims_forest.png"} <= {p.name for p in report.iterdir()}
    text = (report / "report.md").read_text()
    assert "![normal](fig_normal.png)" in text and "NIW per threshold" in text
    assert (report / "fig_normal.png").stat().st_size > 10_000
    assert "## Claims" in text and (report / "report.html").exists()
    per_seed = pd.read_csv(report / "per_seed.csv")  # the claims' table, with each task's ceiling
    assert not per_seed.duplicated(["setting", "method", "seed"]).any()
    caps = per_seed.groupby("setting")["return_cap"].max()
    assert caps["cartpole"] == 500.0 and caps["pole_length"] == 500.0 and np.isnan(caps["catcher"])

    # the report regenerates from the records alone, byte for byte
    files = sorted(p.name for p in report.iterdir())
    first = {name: (report / name).read_bytes() for name in files}
    again = installed.suites("report", str(run_dir))
    assert again.returncode == 0, again.stderr
    assert {name: (report / name).read_bytes() for name in files} == first
    board = installed.suites("leaderboard", str(run_dir), "--out", str(tmp_path / "board"))
    assert board.returncode == 0, board.stderr
    assert "| 1 |" in (tmp_path / "board" / "leaderboard.md").read_text()
    assert (tmp_path / "board" / "leaderboard.csv").exists() and (tmp_path / "board" / "leaderboard.html").exists()
    # published (no pages: an installed copy has none to write), its report the run's claims and headline
    published = installed.suites("publish", str(run_dir), "--no-pages")
    assert published.returncode == 0, published.stderr
    shown = installed.work / "results" / "published" / "all-smoke"
    assert f"published {run_dir.name} -> {shown}" in published.stdout
    assert "wall_time" not in pd.read_parquet(shown / "records.parquet").columns
    assert str(installed.work) not in (shown / "manifest.json").read_text()
    assert (shown / "report" / "claims.csv").read_bytes() == first["claims.csv"]  # records without wall_time
    same = lambda text: [ln for ln in text.splitlines() if "manifest sha256" not in ln]  # noqa: E731 (its own manifest)
    assert same((shown / "report" / "headline.md").read_text()) == same(first["headline.md"].decode())
    refused = installed.suites("publish", str(run_dir), "--no-pages")
    assert refused.returncode == 2 and "already holds a published run (--force replaces it)" in refused.stderr


# run elsewhere: sensitivity in tests/test_sensitivity_run.py, obs_norm's scaling in tests/test_obs_scale.py
BEYOND_THE_PAPER = ("sensitivity", "cartpole_v0", "obs_norm")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cartpole_v0"])
def test_smoke_run_of_the_studies_beyond_the_paper(tmp_path, name):
    """Every setting and method of the CartPole-v0 suite runs, and the report tests the paper's claims
    on it, rescaled to 200 steps."""
    from suites.definition.registry import load_suite

    out = cli("run", name, "--smoke", "--num-cpus", "2", "--out", str(tmp_path / name))
    assert out.returncode == 0, out.stdout + out.stderr
    records = pd.read_parquet(tmp_path / name / "records.parquet")
    for setting in load_suite(name).settings:
        assert set(records[records["setting"] == setting.name]["method"]) == set(setting.methods), setting.name
    report = (tmp_path / name / "report" / "report.md").read_text()
    claims = pd.read_csv(tmp_path / name / "report" / "claims.csv")
    assert "## Claims" in report
    if name == "cartpole_v0":
        assert claims["id"].str.startswith("fig7@cartpole_v0-").any() and claims["id"].str.startswith("fig8@cartpole_v0-").any()
    else:
        assert claims["id"].str.startswith("fig7@flappybird_obsnorm-").any()


def test_output_into_a_closed_pipe_is_quiet():
    """`python -m suites run all --dry-run | head -1`: the reader leaves early; no traceback."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # 1160 lines (~130 kB) do not fit in a pipe's buffer, so the writer is still writing when it closes
    proc = subprocess.Popen([sys.executable, "-m", "suites", "run", "all", "--dry-run", "--seeds", "20",
                             "--seeds-per-trial", "1"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdout.readline().startswith(b"suite all: 1160 trials")
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 0 and b"Traceback" not in err, err


def test_validate_stats_prints_error_rates_with_intervals(tmp_path):
    """The referee's command, tiny: synthetic nulls and a stored per-seed table (two arms of CartPole)."""

    rng = np.random.default_rng(0)
    rows = [{"setting": "cartpole", "method": m, "seed": i, "jump_start": mean + rng.normal(0, 20),
             "final_eval": min(500.0, mean + 60 + rng.normal(0, 40)), "return_cap": 500.0}
            for m, mean in (("rlbnk_switch", 300.0), ("ppo", 250.0)) for i in range(5)]
    path = tmp_path / "run" / "per_seed.csv"
    path.parent.mkdir()
    pd.DataFrame(rows).to_csv(path, index=False)
    out = cli("validate-stats", "--quick", "--reps", "6", "--workers", "1", "--per-seed", str(path),
              "--out", str(tmp_path / "v.md"))
    assert out.returncode == 0, out.stdout + out.stderr
    text = (tmp_path / "v.md").read_text()
    assert '| normal | boundary | pocock | 0.' in text and "| capped | near-cap |" in text
    assert "normal (run), per-seed values resampled" in text and "fig7-cartpole-switch-jumpstart" in text  # the 5 vs 5 splits
    assert "[0.000, " in text  # Clopper-Pearson intervals
    bad = cli("validate-stats", "--quick", "--per-seed", str(tmp_path / "missing.csv"))
    assert bad.returncode == 2 and "cannot be read" in bad.stderr and "Traceback" not in bad.stderr
