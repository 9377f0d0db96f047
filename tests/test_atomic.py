"""occpos.atomic: whole-file writes via a temporary file + rename."""

import os

import pytest

from occpos.atomic import write_bytes_atomic, write_text_atomic


def test_writes_whole_files_in_new_folders_with_the_umask_mode(tmp_path):
    p = tmp_path / "a" / "b" / "out.json"
    assert write_text_atomic(p, "ä\n") == p
    assert p.read_bytes() == "ä\n".encode()
    write_bytes_atomic(p, b"new")
    assert p.read_bytes() == b"new"
    umask = os.umask(0)
    os.umask(umask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask
    assert [q.name for q in p.parent.iterdir()] == ["out.json"]  # no temporary left behind


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    p = tmp_path / "out.txt"
    write_text_atomic(p, "old")
    with pytest.raises(TypeError):
        write_bytes_atomic(p, "not bytes")  # type: ignore[arg-type]
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["out.txt"]
