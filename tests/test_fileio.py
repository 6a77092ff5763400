"""Atomic writes: an interrupted write leaves the old file and no temporary behind."""

from __future__ import annotations

import json
import os
import stat

import pytest

from handover_drake.errors import HandoverError, OutputError
from handover_drake.fileio import (
    MANIFEST_NAME,
    atomic_path,
    output_folder,
    staged_files,
    write_json,
    write_text,
)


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


# --- output folders: one complete run or none -------------------------------------------


def _listing(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_a_finished_run_replaces_the_earlier_one_as_a_whole(tmp_path):
    out = tmp_path / "run"
    with output_folder(out, "first") as stage:
        write_text(stage / "a.txt", "1")
        write_text(stage / "b.txt", "1")
    with output_folder(out, "second") as stage:
        assert stage.parent == tmp_path and stage != out
        write_text(stage / "a.txt", "2")
    assert _listing(out) == [MANIFEST_NAME, "a.txt"]  # b.txt of the first run is gone
    assert (out / "a.txt").read_text() == "2"
    assert _listing(tmp_path) == ["run", f"run/{MANIFEST_NAME}", "run/a.txt"]


def test_a_failed_run_leaves_the_earlier_one_untouched(tmp_path):
    out = tmp_path / "run"
    with output_folder(out) as stage:
        write_text(stage / "summary.json", '{"run": 1}')
    before = {p: (out / p).read_bytes() for p in _listing(out)}
    with pytest.raises(KeyboardInterrupt), output_folder(out) as stage:
        write_text(stage / "summary.json", '{"run": 2}')
        write_text(stage / "log.npz", "new")
        raise KeyboardInterrupt
    assert {p: (out / p).read_bytes() for p in _listing(out)} == before
    assert _listing(tmp_path) == ["run", f"run/{MANIFEST_NAME}", "run/summary.json"]


def test_a_failed_first_run_leaves_no_folder(tmp_path):
    with pytest.raises(RuntimeError), output_folder(tmp_path / "new") as stage:
        write_text(stage / "x.txt", "x")
        raise RuntimeError("simulation failed")
    assert list(tmp_path.iterdir()) == []


def test_a_folder_of_other_files_is_refused_before_any_work(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    ran = []
    with pytest.raises(OutputError, match="not a handover-drake run"):
        with output_folder(tmp_path / "mine"):
            ran.append(True)
    assert ran == [] and (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def test_a_file_added_to_an_earlier_run_is_not_deleted(tmp_path):
    out = tmp_path / "run"
    with output_folder(out) as stage:
        write_text(stage / "summary.json", "{}")
    (out / "my_notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"my_notes\.txt"), output_folder(out):
        pass
    assert (out / "my_notes.txt").read_text() == "mine"


def test_paths_written_into_the_run_name_the_final_folder(tmp_path):
    out = tmp_path / "run"
    with output_folder(out) as stage:
        write_json(stage / "summary.json", {"html": str(stage / "index.html")})
    assert json.loads((out / "summary.json").read_text()) == {"html": str(out / "index.html")}


def test_a_write_error_in_the_run_names_the_final_path(tmp_path):
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(OutputError) as err, output_folder(tmp_path / "run") as stage:
        write_text(stage / "a" / "b.txt", "x")  # fine
        (stage / "blocker").write_text("x")
        write_text(stage / "blocker" / "c.txt", "x")
    assert str(err.value) == (f"cannot write into {tmp_path}/run/blocker: it is a file, not a "
                              "folder; remove it or choose another place")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_staged_files_appear_together_or_not_at_all(tmp_path):
    model, summary = tmp_path / "m.npz", tmp_path / "m.json"
    with pytest.raises(RuntimeError), staged_files(model, summary) as (a, b):
        a.write_text("model")
        raise RuntimeError("solver failed")
    assert list(tmp_path.iterdir()) == []
    with staged_files(model, summary) as (a, b):
        a.write_text("model")
        b.write_text("summary")
        assert not model.exists()
    assert model.read_text() == "model" and summary.read_text() == "summary"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "m.npz"]
