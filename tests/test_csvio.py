"""occpos.csvio: the line reader behind the landmark, points, truth and visits CSV files."""

import pytest

from occpos.csvio import read_csv_lines
from occpos.errors import InputError


def test_lines_keep_their_numbers_and_skip_comments_blanks_and_bom(tmp_path):
    p = tmp_path / "a.csv"
    p.write_bytes("\ufeff# comment\nid , x,y\n\n  # indented comment\n21, 4.7 ,\"2,5\"\n".encode())
    assert read_csv_lines(p) == [(2, ["id", "x", "y"], "id , x,y"), (5, ["21", "4.7", "2,5"], '21, 4.7 ,"2,5"')]


def test_missing_and_unreadable_files_are_named(tmp_path):
    with pytest.raises(InputError, match=r"nope.csv: file not found"):
        read_csv_lines(tmp_path / "nope.csv")
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(InputError, match=r"bin.csv: cannot read as UTF-8 text"):
        read_csv_lines(p)
    (tmp_path / "empty.csv").write_text("# only a comment\n\n")
    assert read_csv_lines(tmp_path / "empty.csv") == []
