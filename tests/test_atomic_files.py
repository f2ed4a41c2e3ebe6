import os

import numpy as np
import pytest

from solver_lib.core.atomic_files import atomic_open, atomic_path


def test_atomic_open_replaces_only_on_success(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_open(target) as fh:
            fh.write("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["out.txt"]
    with atomic_open(target) as fh:
        fh.write("new")
    assert target.read_text() == "new"
    assert sorted(os.listdir(tmp_path)) == ["out.txt"]


def test_atomic_path_keeps_suffix_for_numpy(tmp_path):
    target = tmp_path / "field.npz"
    with atomic_path(target) as tmp:
        assert tmp.endswith(".npz") and os.path.dirname(tmp) == str(tmp_path)
        np.savez(tmp, a=np.arange(3))
    with np.load(target) as data:
        assert data["a"].tolist() == [0, 1, 2]
    assert sorted(os.listdir(tmp_path)) == ["field.npz"]


def test_atomic_path_cleans_up_on_keyboard_interrupt(tmp_path):
    target = tmp_path / "mesh.vtk"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            open(tmp, "w").write("partial")
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []


def test_atomic_open_refuses_read_mode(tmp_path):
    with pytest.raises(ValueError, match="mode"):
        with atomic_open(tmp_path / "x", "r"):
            pass


def test_check_output_path_refuses_before_writing(tmp_path):
    from solver_lib.core.atomic_files import check_output_path

    check_output_path(str(tmp_path / "a.npz"), "--out", ".npz")
    cases = [(str(tmp_path), "is a directory"), (str(tmp_path / "a.txt"), "must end in .npz"),
             (str(tmp_path / "missing" / "a.npz"), "does not exist")]
    for path, message in cases:
        with pytest.raises(ValueError, match=message):
            check_output_path(path, "--out", ".npz")
    assert os.listdir(tmp_path) == []


def test_atomic_files_get_the_mode_open_would_give(tmp_path):
    umask = os.umask(0o022)
    try:
        with atomic_open(tmp_path / "new.txt") as fh:
            fh.write("x")
        assert (os.stat(tmp_path / "new.txt").st_mode & 0o777) == 0o644
        existing = tmp_path / "old.txt"
        existing.write_text("old")
        os.chmod(existing, 0o640)
        with atomic_open(existing) as fh:
            fh.write("new")
        assert (os.stat(existing).st_mode & 0o777) == 0o640
    finally:
        os.umask(umask)
