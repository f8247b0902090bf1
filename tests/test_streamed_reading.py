"""A measurement file read a few MB at a time (issue 28): the pieces are the file's text, its lines
numbered as ``str.splitlines`` numbers them, the plain-number blocks read by numpy's parser exactly
as cell by cell, and what is not a plain number still read (or refused) cell by cell."""

from __future__ import annotations

import numpy as np
import pytest

import optcal.files.input_file as input_file
from optcal.errors import DataError
from optcal.files.csv_numbers import number_block, numbered_blocks, numbered_lines, plain_column
from optcal.files.measurement_file import read_poses

TEXT = "\ufeffpose,q1,q2\r\n1,1.5,-2e-3\r\n\r\nzwei,+.5,7.\n3,1e+2,-0.0\rvier,3,4\n5,6,7"


def test_the_pieces_are_the_text_and_its_lines_are_numbered_as_the_whole_text_numbers_them(tmp_path, monkeypatch):
    path = tmp_path / "m.csv"
    path.write_bytes(TEXT.encode("utf-8") + "\n6,ä,1\n".encode())
    monkeypatch.setattr(input_file, "PIECE_BYTES", 7)  # cut everywhere: inside \r\n pairs, inside 'ä'
    pieces = list(input_file.input_text_pieces(path, "data file", DataError, encoding="utf-8-sig"))
    whole = input_file.read_input_text(path, "data file", DataError, encoding="utf-8-sig")
    raw = path.read_bytes().decode("utf-8-sig")  # newlines as written (read_input_text translates them)
    assert len(pieces) == 5 and "".join(pieces) == raw and all(p.endswith("\n") for p in pieces[:-1])
    assert list(numbered_lines(iter(pieces))) == list(numbered_lines(whole)) == [
        (n, line) for n, line in enumerate(whole.splitlines(), start=1) if line.strip()
    ]


@pytest.mark.parametrize("piece_bytes", [7, 1 << 22])
def test_the_blocks_are_the_numbered_lines_in_blocks(tmp_path, monkeypatch, piece_bytes):
    path = tmp_path / "m.csv"
    path.write_bytes(TEXT.encode("utf-8") + "\n\n6,ä,1\n   \n7,8,9\n".encode())
    monkeypatch.setattr(input_file, "PIECE_BYTES", piece_bytes)
    lines = list(numbered_lines(input_file.input_text_pieces(path, "data file", DataError, encoding="utf-8-sig")))
    pieces = input_file.input_text_pieces(path, "data file", DataError, encoding="utf-8-sig")
    blocks = list(numbered_blocks(pieces, 3, first=1))
    assert [len(b) for _, b in blocks] == [1, 3, 3, 1]  # the header, then three lines a block
    assert [(int(n), line) for at, block in blocks for n, line in zip(at, block, strict=True)] == lines
    assert all(at.dtype.kind == "i" for at, _ in blocks)
    whole = input_file.read_input_text(path, "data file", DataError, encoding="utf-8-sig")
    assert [(int(n), t) for at, b in numbered_blocks(whole, 2) for n, t in zip(at, b, strict=True)] == lines


def test_a_plain_column_is_the_field_csv_reads():
    lines = ["p1,1.5,,x y", ",2,3,", "a b,c,d,e"]
    for k in range(4):
        assert plain_column(lines, ",", k) == [line.split(",")[k] for line in lines]


def test_a_byte_that_is_not_utf8_is_named_where_it_is_in_the_file(tmp_path, monkeypatch):
    path = tmp_path / "m.csv"
    path.write_bytes(b"q1,q2\n" + b"1,2\n" * 10 + b"3,\xff\n")
    monkeypatch.setattr(input_file, "PIECE_BYTES", 5)
    with pytest.raises(DataError, match=r"is not UTF-8 text \(byte 48\)"):
        list(input_file.input_text_pieces(path, "data file", DataError))
    with pytest.raises(DataError, match=r"is not UTF-8 text \(byte 48\)"):
        input_file.read_input_text(path, "data file", DataError)


def test_plain_number_blocks_read_as_cell_by_cell_and_the_rest_is_left_to_it():
    rng = np.random.default_rng(0)
    values = rng.normal(scale=10.0 ** rng.integers(-8, 8, size=(200, 3)), size=(200, 3))
    lines = [f"p{i},{float(a)!r},{float(b)!r},{float(c)!r}" for i, (a, b, c) in enumerate(values)]
    np.testing.assert_array_equal(number_block(lines, ",", 4, [1, 2, 3]), values)  # repr round-trips exactly
    np.testing.assert_array_equal(number_block(["a,.5,7.,-1e3"], ",", 4, [3, 1]), [[-1e3, 0.5]])
    for bad in (["a,1,2"], ["a,1,2,3,4"], ['a,"1",2,3'], ["a,1_5,2,3"], ["a,nan,2,3"], ["a,inf,2,3"], ["a,,2,3"], ["a,0x1,2,3"]):
        assert number_block(bad, ",", 4, [1, 2, 3]) is None, bad


def test_a_file_read_in_pieces_is_the_file_read_whole(tmp_path, monkeypatch):
    path = tmp_path / "m.csv"
    rows = [f"{i},{float(10 * np.sin(i))!r},{float(np.cos(i))!r},{i / 7!r},1,2,3,400,5,600,7,8,9" for i in range(1, 400)]
    rows[123] = rows[123].replace(",1,2,", ',"1",2,')  # a quoted cell: that block cell by cell
    path.write_text("pose,q1,q2,q3,q4,q5,q6,x,y,z,a,b,c\n" + "\n".join(rows) + "\n", encoding="utf-8")
    names = ("q1", "q2", "q3", "q4", "q5", "q6")
    whole = read_poses(path, names, True)
    monkeypatch.setattr(input_file, "PIECE_BYTES", 64)
    pieces = read_poses(path, names, True)
    np.testing.assert_array_equal(pieces.q_rad, whole.q_rad)
    np.testing.assert_array_equal(pieces.T_world_tool, whole.T_world_tool)
    assert pieces.labels == whole.labels == tuple(str(i) for i in range(1, 400))
