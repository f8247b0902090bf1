"""The measured rows of a data file, as the jobs read it: a half-filled template's empty rows left out, counted.

:func:`read_measured` reads a pose list or measurement file through
:func:`optcal.files.measured_rows.measured_rows` (its rows with every
measurement cell empty are the poses not measured yet; its via-poses,
``measure`` 0, are never measured) and returns the labels it left out, which
``calibrate``, ``next`` and ``plan --keep`` state in a warning.
"""

from __future__ import annotations

from pathlib import Path

from optcal.errors import DataError
from optcal.files.input_file import read_input_text
from optcal.files.measured_rows import measured_rows
from optcal.files.measurement_file import parse_poses
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup

__all__ = ["not_measured_words", "read_measured"]


def read_measured(path, setup: Setup, require_measurements: bool) -> tuple[PoseSet, tuple[str, ...]]:
    """A file's measured rows and the labels of the rows not measured yet. A measurement file (one
    with the setup's measurement columns, or any file when measurements are required) is read with
    the setup's ``[measurements]``, as ``calibrate`` reads it; a pose list (joints only, as optcal
    writes them: degrees) as a pose list."""
    text = read_input_text(Path(path), "data file", DataError, encoding="utf-8-sig")
    rows = measured_rows(text, setup.measurements)
    fmt = setup.measurements if require_measurements or rows.has_measurements else None
    poses = parse_poses(
        rows.text,
        setup.chain.joint_names,
        require_measurements,
        source=str(path),
        fmt=fmt,
        prismatic=setup.chain.prismatic,
    )
    return poses, rows.not_measured


def not_measured_words(labels) -> str:
    """The line that says which rows of a half-filled file were left out."""
    shown = ", ".join(labels[:8]) + (", …" if len(labels) > 8 else "")
    return f"{len(labels)} row(s) not measured yet (every measurement cell empty) left out: {shown}"
