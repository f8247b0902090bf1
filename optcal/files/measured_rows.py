"""The rows of a pose list or measurement file that were measured: a half-filled template, via-poses left out.

A lab fills ``measurements_template.csv`` as it measures; read half-filled, its
rows whose measurement cells (``x, y, z`` and the orientation columns, or the
markers' ``x1, y1, z1, …``) are all empty are the poses not measured yet: they
are left out and counted, not refused. A row with some measurement cells filled
and others empty stays (the reader then names the empty cell). Rows whose
``measure`` column is 0 are via-poses of a session (passed, never measured):
they are left out too.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass

from optcal.files.measurement_format import DEFAULT_FORMAT, MeasurementFormat

__all__ = ["MeasuredRows", "measured_rows"]

_MEASUREMENT = re.compile(r"(x|y|z)(\d*)\Z")


@dataclass(frozen=True)
class MeasuredRows:
    """A file's text with the rows not measured left out.

    Attributes:
        text: the CSV text of the header and the rows kept.
        not_measured: labels (the ``pose`` column, else the file line) of the rows with every
            measurement cell empty.
        via_poses: labels of the rows with ``measure`` 0.
        has_measurements: whether the header has measurement columns (a measurement file, or a
            template to fill), not only a pose list's joints.
    """

    text: str
    not_measured: tuple[str, ...] = ()
    via_poses: tuple[str, ...] = ()
    has_measurements: bool = False


def _measurement_columns(header: list[str], fmt: MeasurementFormat) -> list[int]:
    names = {fmt.column(c) for c in ("x", "y", "z", *fmt.orientation_columns)}
    return [k for k, h in enumerate(header) if h in names or _MEASUREMENT.match(h)]


def measured_rows(text: str, fmt: MeasurementFormat | None = None) -> MeasuredRows:
    """The rows of ``text`` to read (see the module docstring); the text unchanged when nothing is left out."""
    fmt = DEFAULT_FORMAT if fmt is None else fmt
    lines = text.splitlines()
    first = next((i for i, line in enumerate(lines) if line.strip()), None)
    if first is None:
        return MeasuredRows(text)
    delim = ";" if lines[first].count(";") > lines[first].count(",") else ","
    try:
        header = [h.strip().lower() for h in next(csv.reader([lines[first]], delimiter=delim))]
    except csv.Error:
        return MeasuredRows(text)  # the reader names the problem
    cols = _measurement_columns(header, fmt)
    measure = header.index("measure") if "measure" in header else None
    label = header.index("pose") if "pose" in header else None
    if not cols and measure is None:
        return MeasuredRows(text)
    d = re.escape(delim)
    if measure is None and not re.search(rf"{d}[ \t]*(?:{d}|\r?$)|^[ \t]*{d}", text, re.M):
        return MeasuredRows(text, has_measurements=True)  # no empty cell anywhere: every row is measured
    kept, empty, vias = list(lines), [], []  # a row left out becomes a blank line: line numbers stay
    for i in range(first + 1, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        try:
            cells = next(csv.reader([line], delimiter=delim))
        except csv.Error:
            continue
        name = cells[label].strip() if label is not None and label < len(cells) else str(i + 1)
        if measure is not None and measure < len(cells) and cells[measure].strip() == "0":
            vias.append(name)
            kept[i] = ""
        elif cols and len(cells) == len(header) and not any(cells[k].strip() for k in cols):
            empty.append(name)
            kept[i] = ""
    if not empty and not vias:
        return MeasuredRows(text, has_measurements=bool(cols))
    return MeasuredRows("\n".join(kept) + "\n", tuple(empty), tuple(vias), bool(cols))
