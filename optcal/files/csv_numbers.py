"""Numbers from CSV text: lines split a few MB at a time, blocks read column-wise, the first bad cell named.

A block of plain lines (no quotes, every line its header's number of fields) whose cells
are all finite numbers is read by numpy's C parser in one call (:func:`number_block`);
else one column at a time (one regular expression over the column); else cell by cell,
so the error names the file, the line and the column of the first cell that is not a
finite number.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence

import numpy as np

from optcal.errors import DataError

__all__ = [
    "BLOCK_ROWS",
    "csv_rows",
    "number_block",
    "numbered_blocks",
    "numbered_lines",
    "parse_block",
    "parse_float",
    "plain_column",
    "sniff_delimiter",
]


def sniff_delimiter(header: str) -> str:
    return ";" if header.count(";") > header.count(",") else ","


_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\Z")  # what a CSV number looks like: no 1_5


def parse_float(text: str, source: str, line: int, column: str) -> float:
    try:
        if not _NUMBER.match(text) and text.lower().lstrip("+-") not in ("nan", "inf", "infinity"):
            raise ValueError(text)
        v = float(text)
    except ValueError:
        raise DataError(
            f"{source}:{line}: column '{column}' holds '{text}', not a number (use '.' as decimal point)"
        ) from None
    if not math.isfinite(v):
        raise DataError(f"{source}:{line}: column '{column}' is {text}; every value must be finite")
    return v


BLOCK_ROWS = 50_000  # data rows parsed at a time
_SPLIT_CHARS = 1 << 22  # characters split into lines at a time
_NUMBER_TEXT = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_NUMBERS = re.compile(rf"(?:{_NUMBER_TEXT}\n)*{_NUMBER_TEXT}\Z")  # a column of numbers, one per line


def csv_rows(lines: Iterable[tuple[int, str]], delim: str, source: str) -> list[list[str]]:
    try:
        return list(csv.reader(io.StringIO("\n".join(ln for _, ln in lines)), delimiter=delim))
    except csv.Error as err:
        raise DataError(f"{source}: not a readable CSV file ({err}); one pose per row, numbers only") from None


def _number_column(cells: list[str]) -> np.ndarray | None:
    """The column's numbers when every cell is a finite number (one regex over the column), else None."""
    if not cells or not _NUMBERS.match("\n".join(cells)):
        return None
    v = np.array(cells, dtype=float)
    return v if np.isfinite(v).all() else None


def number_block(lines: list[str], delim: str, n_fields: int, columns: list[int]) -> np.ndarray | None:
    """The numbers (len(lines), len(columns)) of ``columns`` of plain CSV lines, or None.

    None (read them cell by cell instead, which names what is wrong) unless every line has
    ``n_fields`` fields and no quote or NUL, and every cell of ``columns`` is a finite number
    as :data:`_NUMBER` spells one: numpy's parser refuses what the regex does (``1_5``,
    ``0x10``, ``1d3``, blanks) and reads the rest as Python's ``float`` does (correctly
    rounded); NaN and infinities are caught after.
    """
    text = "\n".join(lines)
    if '"' in text or "\0" in text or text.count(delim) != len(lines) * (n_fields - 1):
        return None
    if any(line.count(delim) != n_fields - 1 for line in lines):
        return None
    try:
        values = np.loadtxt(
            io.StringIO(text), delimiter=delim, usecols=columns, dtype=float, ndmin=2, comments=None, encoding=None
        )
    except ValueError:
        return None
    return values if values.shape == (len(lines), len(columns)) and np.isfinite(values).all() else None


def numbered_lines(text: str | Iterable[str]) -> Iterator[tuple[int, str]]:
    """``(line number, line)`` of the non-blank lines, as ``str.splitlines`` of the whole text
    numbers them, split a few MB at a time (never a list of every line of a large file).

    ``text``: the text, or its pieces each ending after a newline
    (:func:`optcal.files.input_file.input_text_pieces`).
    """
    number = 0
    for piece in _pieces(text) if isinstance(text, str) else text:
        for line in piece.splitlines():
            number += 1
            if line.strip():
                yield number, line


def numbered_blocks(text: str | Iterable[str], rows: int, first: int = 1) -> Iterator[tuple[np.ndarray, list[str]]]:
    """:func:`numbered_lines` a block at a time: ``(line numbers (k,) int, lines)`` of the first
    ``first`` non-blank lines (the header), then of ``rows`` lines each (the last block shorter),
    without a Python object per line beyond the line itself."""
    numbers: list[np.ndarray] = []
    lines: list[str] = []
    size, want, number = 0, first, 0
    for piece in _pieces(text) if isinstance(text, str) else text:
        got = piece.splitlines()
        kept = [line for line in got if line.strip()]
        if len(kept) == len(got):
            at = np.arange(number + 1, number + len(got) + 1)
        else:
            at = number + 1 + np.flatnonzero([bool(line.strip()) for line in got])
        number += len(got)
        numbers.append(at)
        lines += kept
        size += len(kept)
        while size >= want:
            joined = np.concatenate(numbers)
            yield joined[:want], lines[:want]
            numbers, lines, size = [joined[want:]], lines[want:], size - want
            want = rows
    if size:
        yield np.concatenate(numbers), lines


def plain_column(lines: list[str], delim: str, k: int) -> list[str]:
    """Field ``k`` of each of ``lines`` that :func:`number_block` read (plain: no quotes, each its
    header's number of fields, so a field is what lies between delimiters)."""
    return [line.split(delim, k + 1)[k] for line in lines]


def _pieces(text: str) -> Iterator[str]:
    """``text`` a few MB at a time, each piece cut after a newline (a \\r\\n pair stays whole)."""
    pos = 0
    while pos < len(text):
        end = text.find("\n", pos + _SPLIT_CHARS)
        end = len(text) if end < 0 else end + 1
        yield text[pos:end]
        pos = end


def parse_block(
    block: Sequence[Sequence[str]],
    line_no: Sequence[int],
    header: Sequence[str],
    seen: Mapping[str, int],
    numeric: Sequence[str],
    marker_cols: Sequence[str],
    source: str,
) -> tuple[np.ndarray, np.ndarray]:
    """``(values, marker values)`` of the CSV rows ``block`` (file lines ``line_no``).

    Column-wise when every cell is a number; otherwise the cell-by-cell reading
    below finds the first bad cell, row by row, and names it.
    """
    n = len(block)
    values = np.empty((n, len(numeric)))
    mvalues = np.full((n, len(marker_cols)), np.nan)
    if all(len(row) == len(header) for row in block):
        ok = True
        for k, col in enumerate(numeric):
            v = _number_column([row[seen[col]].strip() for row in block])
            if v is None:
                ok = False
                break
            values[:, k] = v
        for k, col in enumerate(marker_cols if ok else []):
            cells = [row[seen[col]].strip() for row in block]
            given = [i for i, c in enumerate(cells) if c]
            v = _number_column([cells[i] for i in given]) if given else np.zeros(0)
            if v is None:
                ok = False
                break
            mvalues[np.asarray(given, dtype=int), k] = v
        if ok:
            return values, mvalues
    for r, row in enumerate(block):
        line = line_no[r]
        if len(row) != len(header):
            raise DataError(f"{source}:{line}: row has {len(row)} fields but the header has {len(header)}")
        for k, col in enumerate(numeric):
            values[r, k] = parse_float(row[seen[col]].strip(), source, line, col)
        for k, col in enumerate(marker_cols):
            cell = row[seen[col]].strip()
            if cell:  # an empty cell drops that marker in this pose
                mvalues[r, k] = parse_float(cell, source, line, col)
    return values, mvalues
