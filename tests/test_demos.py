import json
import zipfile

import numpy as np
import pytest

from suites.execution.demos import collect
from suites.store import demos as D
from suites.envs.cartpole import make_cartpole
from suites.experts import cartpole_controller


@pytest.fixture()
def small(tmp_path):
    demos = collect(cartpole_controller, make_cartpole(), 300, 5, {"task": "cartpole", "expert": "controller",
                                                                     "physics": {"pole_length": 1.0}})
    path = tmp_path / "d.npz"
    D.save(demos, path)
    return demos, path


def test_collect_records_transitions_and_metadata(small):
    demos, _ = small
    assert len(demos) == 300 and demos.obs.shape == (300, 4) and demos.next_obs.shape == (300, 4)
    # consecutive transitions: next_obs of a non-final step is the next obs
    cont = ~(demos.terminated | demos.truncated)
    np.testing.assert_array_equal(demos.next_obs[:-1][cont[:-1]], demos.obs[1:][cont[:-1]])
    assert demos.truncated[-1]  # the collection cut the last episode
    assert demos.meta["seed"] == 5 and demos.meta["n_pairs"] == 300 and demos.meta["format_version"] == 1
    assert demos.meta["sha256"] == demos.sha256


def test_roundtrip(small):
    demos, path = small
    back = D.load(path, expect={"task": "cartpole"})
    for name in D.ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(demos, name))
    assert back.meta == demos.meta


def one_line_error(path, **kw):
    with pytest.raises(D.DemoFileError) as info:
        D.load(path, **kw)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    return message


def test_missing_file(tmp_path):
    assert "file not found" in one_line_error(tmp_path / "nope.npz")


def test_truncated_file(small, tmp_path):
    _, path = small
    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert "truncated or corrupt" in one_line_error(cut)


def test_garbage_file(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"this is not a zip file at all")
    assert "corrupt" in one_line_error(bad)


def test_modified_content_is_detected(small, tmp_path):
    demos, path = small
    tampered = tmp_path / "t.npz"
    arrays = demos.arrays()
    arrays["actions"] = 1 - arrays["actions"]
    np.savez(tampered, meta=np.array(json.dumps(demos.meta)), **arrays)
    assert "content hash" in one_line_error(tampered)


def test_not_a_demo_file(tmp_path):
    other = tmp_path / "o.npz"
    np.savez(other, weights=np.zeros(3))
    assert "missing" in one_line_error(other)


def test_newer_format_version(small, tmp_path):
    demos, _ = small
    newer = tmp_path / "v9.npz"
    np.savez(newer, meta=np.array(json.dumps({**demos.meta, "format_version": 9})), **demos.arrays())
    assert "format version 9" in one_line_error(newer)


def test_mismatched_metadata(small):
    _, path = small
    msg = one_line_error(path, expect={"physics": {"pole_length": 3.0}})
    assert "physics" in msg and "3.0" in msg


def test_save_is_atomic_and_leaves_no_temp_files(small, tmp_path):
    demos, path = small
    D.save(demos, path)  # overwrite in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]
    assert zipfile.is_zipfile(path)
