"""Numbers from CSV text: lines split a few MB at a time, blocks read column-wise, the first bad cell named.

A block of rows whose cells are all numbers is read one column at a time (one regular
expression over the column); otherwise cell by cell, so the error names the file, the
line and the column of the first cell that is not a finite number.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence

import numpy as np

from optcal.errors import DataError

__all__ = ["BLOCK_ROWS", "csv_rows", "numbered_lines", "parse_block", "parse_float", "sniff_delimiter"]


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


def numbered_lines(text: str) -> Iterator[tuple[int, str]]:
    """``(line number, line)`` of the non-blank lines, as ``text.splitlines()`` numbers them,
    split a few MB at a time (never a list of every line of a large file)."""
    number, pos = 0, 0
    while pos < len(text):
        end = text.find("\n", pos + _SPLIT_CHARS)  # cut after a newline: a \r\n pair stays whole
        end = len(text) if end < 0 else end + 1
        for line in text[pos:end].splitlines():
            number += 1
            if line.strip():
                yield number, line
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
