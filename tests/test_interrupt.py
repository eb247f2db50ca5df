"""Ctrl-C on `--seeds auto` takes the fixed run's path: its rounds are runs of the runner, whose
interruption (tests/test_resume.py, end to end) reaches the command line as one line and exit 130."""

from pathlib import Path

from suites import cli
from suites.execution import adaptive
from suites.execution.runner import RunInterrupted


def test_an_interrupted_adaptive_round_is_one_line_and_exit_130(tmp_path, monkeypatch, capsys):
    rounds = []

    def interrupted(the_plan, run_dir, **kwargs):
        rounds.append(len(the_plan.seeds))
        raise RunInterrupted(Path(run_dir), 3, len(the_plan.trials))

    monkeypatch.setattr(adaptive, "execute", interrupted)
    run_dir = tmp_path / "run"
    assert cli.main(["run", "normal", "--seeds", "auto", "--out", str(run_dir), "--no-report"]) == 130
    assert rounds == [7]  # the first round (the first look where Figure 7 can decide), and nothing after it
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert err[-1] == (f"interrupted: 3 of 168 trials finished; resume with python -m suites run normal "
                       f"--resume {run_dir.resolve()}")
    assert not any("failed" in line for line in err)
