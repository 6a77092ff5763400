"""Atomic writes: an interrupted write leaves the old file and no temporary behind."""

from __future__ import annotations

import os
import stat

import pytest

from handover_drake.errors import HandoverError
from handover_drake.fileio import atomic_path, write_json, write_text


def test_failed_write_keeps_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "summary.json"
    write_json(target, {"a": 1})
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == '{\n  "a": 1\n}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_written_file_has_umask_mode(tmp_path):
    target = tmp_path / "out" / "note.txt"
    write_text(target, "hello")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    assert target.read_text() == "hello"


def test_writing_onto_a_folder_is_a_clear_error(tmp_path):
    with pytest.raises(HandoverError, match="is a folder"):
        write_text(tmp_path, "x")
