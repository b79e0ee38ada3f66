import pytest

from metro.errors import MetroError, OutputExistsError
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


def test_output_dir_force_replaces_its_own_folder_whole(tmp_path):
    with OutputDir(tmp_path / "out", force=False) as tmp:
        (tmp / "old.txt").write_text("old")
    with OutputDir(tmp_path / "out", force=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [".metro-output", "new.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_force_never_replaces_a_folder_metro_did_not_write(tmp_path):
    (tmp_path / "thesis").mkdir()
    (tmp_path / "thesis" / "chapter1.txt").write_text("years of work")
    with pytest.raises(OutputExistsError, match="metro did not write; not replacing it"):
        OutputDir(tmp_path / "thesis", force=True)
    assert (tmp_path / "thesis" / "chapter1.txt").read_text() == "years of work"
    (tmp_path / "empty").mkdir()
    with OutputDir(tmp_path / "empty", force=True) as tmp:  # an empty folder may be used
        (tmp / "a").write_text("a")


def test_output_dir_refuses_a_folder_holding_an_input(tmp_path):
    with OutputDir(tmp_path / "cell", force=False) as tmp:  # even a folder metro wrote
        (tmp / "cell.toml").write_text("x")
    with pytest.raises(OutputExistsError, match="holds the input"):
        OutputDir(tmp_path / "cell", force=True, inputs=[tmp_path / "cell" / "cell.toml"])
    with pytest.raises(OutputExistsError, match="holds the input"):
        OutputDir(tmp_path, force=True, inputs=[tmp_path / "cell" / "cell.toml"])


def test_dot_and_files_as_output_folders(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with OutputDir(".", force=True) as tmp:  # empty cwd: allowed, and "." works
        (tmp / "r.json").write_text("{}")
    assert (tmp_path / "r.json").is_file()
    (tmp_path / "afile").write_text("x")
    with pytest.raises(OutputExistsError, match="not a folder"):
        OutputDir(tmp_path / "afile", force=True)


def test_force_never_replaces_a_non_regular_file(tmp_path):
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(OutputExistsError, match="not a regular file"):
        write_text_atomic(tmp_path / "d.csv", "x", force=True)


def test_write_errors_name_the_users_path(tmp_path):
    import os

    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    try:
        if os.access(ro, os.W_OK):  # root ignores permissions: use a path under a file instead
            target = tmp_path / "afile" / "x.csv"
            (tmp_path / "afile").write_text("")
        else:
            target = ro / "x.csv"
        with pytest.raises(MetroError, match=f"cannot write {target}"):
            write_text_atomic(target, "x")
    finally:
        os.chmod(ro, 0o700)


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
