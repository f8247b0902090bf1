"""Timestamped CSV logs: one stream per file, read as a bag topic would be.

A log has a ``time`` column (seconds, any epoch; its stamps serve as both header
and receive times) and, by what ``[recording]`` reads it as (the file's name is
its topic: ``limb_joint_states = "leg_log.csv"``):

- joint states: one column per joint, by its recorded name, in the setup's
  ``[measurements] angle_unit`` (prismatic joints in its ``length_unit``);
- a pose: ``x, y, z`` in ``length_unit`` and the orientation columns of
  ``[measurements] orientation`` (``a, b, c`` KUKA A/B/C by default), with
  ``[measurements] columns`` renaming them as in a measurement file;
- a wrench: ``fx, fy, fz`` [N], ``mx, my, mz`` [N·m].

Comma or semicolon delimited, header names case-insensitive.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from optcal.errors import DataError
from optcal.files.input_file import read_input_text
from optcal.files.measurement_format import MeasurementFormat
from optcal.files.units import length_to_m, matrix_to_quaternion, orientation_to_matrix
from optcal.recording.bag_reader import TopicData
from optcal.recording.message_decoding import Decoded

__all__ = ["CSV_TYPE", "TIME_COLUMN", "csv_log_columns", "is_csv_log", "read_csv_log"]

TIME_COLUMN = "time"
CSV_TYPE = "csv log"
_WRENCH = ("fx", "fy", "fz", "mx", "my", "mz")


def is_csv_log(path: str | Path) -> bool:
    return Path(path).suffix.lower() == ".csv"


def _table(path: Path) -> tuple[list[str], np.ndarray]:
    """``(header (lower case), values (N, columns))`` of a numeric CSV log."""
    text = read_input_text(path, "recording log", DataError, encoding="utf-8-sig")
    lines = text.splitlines()
    body = [(k + 1, ln) for k, ln in enumerate(lines) if ln.strip()]
    if not body:
        raise DataError(f"{path}: the log is empty; expected a header row with {TIME_COLUMN} and the values")
    delim = ";" if body[0][1].count(";") > body[0][1].count(",") else ","
    header = [h.strip().lower() for h in body[0][1].split(delim)]
    if TIME_COLUMN not in header:
        raise DataError(f"{path}: no '{TIME_COLUMN}' column (seconds); found: {', '.join(header)}")
    if len(body) < 2:
        raise DataError(f"{path}: the log has a header but no rows")
    try:
        values = np.loadtxt([ln for _, ln in body[1:]], delimiter=delim, ndmin=2, dtype=float)
    except ValueError:
        values = None
    if values is None or values.shape[1] != len(header) or not np.isfinite(values[:, header.index(TIME_COLUMN)]).all():
        _first_bad_cell(path, body[1:], header, delim)
    return header, values


def _first_bad_cell(
    path: Path, rows: Sequence[tuple[int, str]], header: Sequence[str], delim: str
) -> NoReturn:
    for line, text in rows:
        cells = text.split(delim)
        if len(cells) != len(header):
            raise DataError(f"{path}:{line}: row has {len(cells)} fields but the header has {len(header)}")
        for name, cell in zip(header, cells, strict=True):
            try:
                v = float(cell)
            except ValueError:
                raise DataError(f"{path}:{line}: column '{name}' holds '{cell.strip()}', not a number") from None
            if name == TIME_COLUMN and not np.isfinite(v):
                raise DataError(f"{path}:{line}: the time is {cell.strip()}; every time must be finite")
    raise DataError(f"{path}: not a readable numeric log")


def _columns(path: Path, header: list[str], wanted: list[str], what: str) -> list[int]:
    missing = [c for c in wanted if c not in header]
    if missing:
        raise DataError(
            f"{path}: a {what} log needs column(s) {', '.join(missing)}; found: {', '.join(header)} "
            '(rename with [measurements] columns = { x = "..." })'
        )
    return [header.index(c) for c in wanted]


def csv_log_columns(path: str | Path) -> list[str]:
    """The value columns of a log (its header without ``time``, lower case)."""
    header, _ = _table(Path(path))
    return [h for h in header if h != TIME_COLUMN]


def read_csv_log(path: str | Path, kind: str, fmt: MeasurementFormat) -> TopicData:
    """The log at ``path`` as a :class:`~optcal.recording.bag_reader.TopicData` of ``kind``.

    Joint states keep the file's numbers (the joint mapping converts them with
    ``fmt``: it knows which joints are prismatic); a pose becomes
    ``x, y, z`` [m], ``qx, qy, qz, qw`` as a PoseStamped; a wrench ``fx … mz``.
    """
    p = Path(path)
    if kind == "tf":
        raise DataError(f"{p}: a CSV log cannot hold /tf; record the pose (measurer_pose) or the joints instead")
    header, values = _table(p)
    stamp_ns = np.round(values[:, header.index(TIME_COLUMN)] * 1e9).astype(np.int64)
    index = np.arange(values.shape[0])
    if kind == "joint_state":
        names = tuple(h for h in header if h != TIME_COLUMN)
        decoded = Decoded(index, stamp_ns, values[:, [header.index(n) for n in names]])
        return TopicData(p.name, CSV_TYPE, stamp_ns, {names: decoded})
    if kind == "wrench":
        cols = _columns(p, header, [fmt.column(c) for c in _WRENCH], "wrench")
        return TopicData(p.name, CSV_TYPE, stamp_ns, {"": Decoded(index, stamp_ns, values[:, cols])})
    cols = _columns(p, header, [fmt.column(c) for c in ("x", "y", "z")], "pose")
    ori = _columns(p, header, [fmt.column(c) for c in fmt.orientation_columns], "pose")
    if not ori:
        raise DataError(f'{p}: a pose log needs the orientation; [measurements] orientation = "none" has none')
    xyz = length_to_m(values[:, cols], fmt.length_unit)
    quat = matrix_to_quaternion(orientation_to_matrix(values[:, ori], fmt.orientation, fmt.angle_unit))
    pose = np.hstack([xyz, quat[:, 1:], quat[:, :1]])  # x, y, z, qx, qy, qz, qw as a PoseStamped
    return TopicData(p.name, CSV_TYPE, stamp_ns, {"": Decoded(index, stamp_ns, pose)})
