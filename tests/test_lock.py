"""The committed lock installs from PyPI alone, and the drift check reads it as PEP 440 does."""

import re
import tomllib

from suites.execution.provenance import LOCK_PATH, ROOT, local_labels, matches, package_drift, read_lock


def test_no_pin_in_the_lock_carries_a_local_version_label():
    # PyPI serves no local builds (torch's +cpu): one such pin and a user's `pip install -c` stops at once
    labelled = {name: version for name, version in read_lock().items() if "+" in version}
    assert not labelled, f"{LOCK_PATH.name} pins local builds PyPI does not serve: {labelled}"


def test_every_dependency_of_the_project_is_pinned_in_the_lock():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = list(project["dependencies"]) + list(project["optional-dependencies"]["test"])
    pins = read_lock()
    names = {re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9._-]+", d).group(0)).lower() for d in wanted}
    assert names - set(pins) == set()


def test_a_local_build_of_the_pinned_release_matches_and_its_label_is_recorded(tmp_path):
    lock = tmp_path / "requirements.lock"
    lock.write_text("numpy==2.2.6\n    # via torch\ntorch==2.13.0\n")
    same = package_drift(lock, have={"torch": "2.13.0+cpu", "numpy": "2.2.6"})
    assert same["differs"] == {}
    assert same["local_labels"] == {"torch": "cpu"}
    newer = package_drift(lock, have={"torch": "2.14.0+cpu", "numpy": "2.2.6"})
    assert newer["differs"] == {"torch": {"installed": "2.14.0+cpu", "locked": "2.13.0"}}


def test_a_pin_with_a_local_label_needs_that_build():
    assert matches("2.13.0+cpu", "2.13.0+cpu")
    assert not matches("2.13.0", "2.13.0+cpu")
    assert not matches("2.13.0+cu126", "2.13.0+cpu")
    assert matches("2.13.0", "2.13.0")
    assert not matches("2.13.0", None)
    assert not matches("2.13.01", "2.13.0")
    assert local_labels({"torch": "2.13.0+cpu", "numpy": "2.2.6"}) == {"torch": "cpu"}

