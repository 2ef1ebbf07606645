"""Atomic outputs: normal permissions, no partial file, nothing left behind."""

import os
import stat

import pytest

from metriccoarsen.model.atomic import atomic_path, write_text


def test_success_replaces_with_default_permissions(tmp_path):
    p = tmp_path / "out.json"
    p.write_text("old")
    write_text(p, "new")
    assert p.read_text() == "new"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask  # not mkstemp's 0600
    assert [q.name for q in tmp_path.iterdir()] == ["out.json"]


def test_failure_keeps_old_file_and_leaves_no_temp(tmp_path):
    p = tmp_path / "out.vtu"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            open(tmp, "w").write("partial")
            raise RuntimeError("writer failed")
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["out.vtu"]


def test_missing_folder_is_reported(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_text(tmp_path / "nodir" / "x.json", "{}")
