"""A file given where poses or measurements go: a measurement file in the setup's format, or optcal's pose list.

``score``, ``simulate --plan``, ``plan --test-poses`` and the like take either
kind. A measurement file is written in the lab's format, the setup's
``[measurements]`` table (units, orientation, column names); a pose list is
written by optcal (``plan.csv``, ``add.csv``: joints in degrees, prismatic
joints in mm, optcal's column names). The header tells them apart:

- it holds the measured point's columns as ``[measurements]`` names them
  (``x, y, z`` or the mapped ``x1, y1, z1``), or the joint columns under the
  mapped names only: a measurement file, read with ``[measurements]``;
- otherwise: a pose list in optcal's own format.

So a file that ``calibrate`` reads in metres is scored in metres too.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy.typing as npt

from optcal.errors import DataError
from optcal.files.csv_numbers import csv_rows, numbered_lines, sniff_delimiter
from optcal.files.input_file import input_path, read_input_text
from optcal.files.measurement_columns import POSITION_COLUMNS
from optcal.files.measurement_file import parse_poses
from optcal.files.measurement_format import DEFAULT_FORMAT, MeasurementFormat
from optcal.files.pose_set import PoseSet

__all__ = ["is_in_format", "read_dataset"]


def is_in_format(header: Sequence[str], joint_names: Sequence[str], fmt: MeasurementFormat) -> bool:
    """Whether a file with ``header`` (its column names) is written in ``fmt`` rather than optcal's format."""
    seen = {h.strip().lower(): k for k, h in enumerate(header)}
    points = [[fmt.column(f"{c}{k}") for c in POSITION_COLUMNS] for k in ("", *range(1, 100))]
    if any(all(c in seen for c in point) for point in points):
        return True
    own = [j.lower() for j in joint_names]
    mapped = [fmt.column(j) for j in own]
    return mapped != own and all(c in seen for c in mapped) and not all(c in seen for c in own)


def read_dataset(
    path: object,
    joint_names: Sequence[str],
    fmt: MeasurementFormat | None,
    prismatic: npt.ArrayLike | None = None,
    argument: str = "data",
) -> PoseSet:
    """A pose list or measurement file (see the module docstring), as a :class:`PoseSet`."""
    p = input_path(path, argument, "a pose list or measurement file (CSV) or a PoseSet")
    text = read_input_text(p, "data file", DataError, encoding="utf-8-sig")
    fmt = DEFAULT_FORMAT if fmt is None else fmt
    first = next(numbered_lines(text), None)
    if first is not None and fmt != DEFAULT_FORMAT:
        header = csv_rows([first], sniff_delimiter(first[1]), str(p))[0]
        if not is_in_format(header, joint_names, fmt):
            fmt = DEFAULT_FORMAT
    return parse_poses(text, joint_names, source=str(p), fmt=fmt, prismatic=prismatic)
