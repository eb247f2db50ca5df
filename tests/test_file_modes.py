"""Run folders are shared in labs: what the suite writes has the mode the umask gives."""

import os

from suites.store.runs import atomic_write_bytes


def test_files_follow_the_umask(tmp_path):
    # mkstemp makes 0600; a lab's shared results folder needs what a plain open() gives
    for mask, mode in ((0o022, 0o644), (0o027, 0o640), (0o077, 0o600)):
        before = os.umask(mask)
        try:
            atomic_write_bytes(tmp_path / f"f{mask:o}", b"x")
        finally:
            os.umask(before)
        assert (tmp_path / f"f{mask:o}").stat().st_mode & 0o777 == mode
