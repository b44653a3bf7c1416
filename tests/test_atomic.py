"""Atomic writes: complete files or none, the usual permissions, no temp files left behind."""
import os
import stat

import pytest

from pipeline.atomic import atomic_open, write_json, write_text


def test_written_file_has_umask_mode_and_no_temp_left(tmp_path):
    target = tmp_path / "sub" / "table.csv"
    write_text(target, "a,b\n1,2\n")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask
    assert target.read_text() == "a,b\n1,2\n"
    assert [p.name for p in target.parent.iterdir()] == ["table.csv"]


def test_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "metrics.json"
    write_json(target, {"a": 1})
    with pytest.raises(RuntimeError):
        with atomic_open(target, "w") as handle:
            handle.write('{"a": 2, "trunc')  # a writer dying half-way through
            raise RuntimeError("killed")
    assert target.read_text() == '{\n  "a": 1\n}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_write_folder_replaces_the_set_of_figures(tmp_path):
    from pipeline.atomic import write_folder

    folder = tmp_path / "figures"
    write_folder(folder, {"a.png": b"A", "b.png": b"B"})
    (folder / "notes.txt").write_text("kept: not a figure")
    write_folder(folder, {"b.png": b"B2", "c.png": b"C"})
    assert sorted(p.name for p in folder.iterdir()) == ["b.png", "c.png", "notes.txt"]
    assert (folder / "b.png").read_bytes() == b"B2"
