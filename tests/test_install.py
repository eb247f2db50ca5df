"""The installed package (tests/installed.py): not the checkout, its data, its entry points. Its
smoke run, from another folder, is the smoke of every suite (tests/test_cli.py)."""

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("install")]


def test_the_installed_package_is_not_the_checkout(installed):
    from suites.locations import checkout

    got = installed.run("-c", "import suites, rlbnk, rlbnk_baselines, suites.locations as l; "
                              "print(suites.__file__); print(l.checkout()); print(l.MEASURED_TIMINGS.exists())")
    assert got.returncode == 0, got.stderr
    where, root, measured = got.stdout.split()
    assert "site-packages" in where and not where.startswith(str(checkout()))
    assert root == "None" and measured == "True"


def test_list_version_and_the_console_script(installed):
    import subprocess

    listed = installed.suites("list")
    assert listed.returncode == 0, listed.stderr
    assert "normal:" in listed.stdout and "sparse_reward:" in listed.stdout and "rlbnk_switch" in listed.stdout
    version = subprocess.run([str(installed.python.parent / "rlbnk-suite"), "--version"], capture_output=True,
                             text=True, cwd=installed.work)
    assert version.returncode == 0 and version.stdout.strip() == "python -m suites 0.1.0", version.stderr


def test_the_dry_run_estimates_from_the_packaged_measurements(installed):
    got = installed.suites("run", "normal", "--dry-run")
    assert got.returncode == 0, got.stderr
    assert "expected" in got.stdout and "rates: " in got.stdout
    assert "costs.toml" not in got.stdout.splitlines()[-1]  # published timings, not the fallback table


def test_the_generated_pages_need_a_checkout(installed):
    got = installed.suites("docs", "--check")
    assert got.returncode == 2 and got.stderr.count("\n") == 1
    assert "run `suites docs` in a git checkout" in got.stderr
