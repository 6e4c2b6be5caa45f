"""Atomic writes: the mode of the files they make, the partial files of killed writes, and
the check that an output path can be written before long work starts."""

from __future__ import annotations

import os
import stat

import pytest

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.files import atomic_path, check_writable, partial_files, remove_partial_files, write_text_atomic


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_atomic_writes_get_the_mode_the_umask_gives_not_0600(tmp_path, umask):
    old = os.umask(umask)
    try:
        path = write_text_atomic(tmp_path / "shared" / "cache.json", "{}")
        plain = tmp_path / "plain.txt"
        plain.write_text("")  # what open() makes under this umask
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask == stat.S_IMODE(plain.stat().st_mode)


def test_partial_files_of_killed_writes_are_found_and_removed(tmp_path):
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "model.zip", suffix=".zip") as tmp:
        assert tmp in partial_files(tmp_path)  # what a killed writer leaves behind
        raise RuntimeError("an error removes it at once")
    assert partial_files(tmp_path) == []
    left = tmp_path / ".step_0000000150.zip.partial-abcd1234.zip"
    left.write_bytes(b"PK")
    keep = [tmp_path / "step_0000000150.zip", tmp_path / ".hidden"]
    for path in keep:
        path.write_bytes(b"")
    assert remove_partial_files(tmp_path, tmp_path / "missing") == [left]
    assert not left.exists() and all(p.exists() for p in keep)


def test_outputs_that_cannot_be_written_are_refused_before_the_work(tmp_path):
    assert check_writable(tmp_path / "new" / "deeper" / "video.mp4") == tmp_path / "new" / "deeper" / "video.mp4"
    assert not (tmp_path / "new").exists()  # checked, not made
    (tmp_path / "file.txt").write_text("")
    for path, folder, match in (
        ("/proc/x.mp4", False, "'/proc/x.mp4' cannot be written"),
        (tmp_path / "file.txt" / "video.mp4", False, "is not a folder"),
        (tmp_path, False, "is a folder; give a file name"),
        (tmp_path / "file.txt", True, "is a file; give a folder"),
    ):
        with pytest.raises(InputError, match=match):
            check_writable(path, "output", folder=folder)
    assert partial_files(tmp_path) == []
