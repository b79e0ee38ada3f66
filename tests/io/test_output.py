import pytest

from metro.errors import OutputExistsError
from metro.io.output import OutputDir, write_text_atomic


def test_atomic_write_refuses_overwrite(tmp_path):
    path = tmp_path / "a.json"
    write_text_atomic(path, "one")
    with pytest.raises(OutputExistsError, match="exists; use --force"):
        write_text_atomic(path, "two")
    assert path.read_text() == "one"
    write_text_atomic(path, "two", force=True)
    assert path.read_text() == "two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_output_dir_leaves_nothing_on_failure(tmp_path):
    with pytest.raises(RuntimeError), OutputDir(tmp_path / "out", force=False) as tmp:
        (tmp / "half.txt").write_text("x")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_output_dir_force_replaces_whole_folder(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "old.txt").write_text("old")
    with OutputDir(tmp_path / "out", force=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["new.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_outputs_are_readable_by_others(tmp_path):
    import os
    import stat

    old = os.umask(0o022)
    try:
        path = write_text_atomic(tmp_path / "r.json", "x")
        with OutputDir(tmp_path / "dir", force=False) as tmp:
            (tmp / "a").write_text("y")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "dir").stat().st_mode) == 0o755
