"""Pose lists and measurement files (CSV).

Columns (header names case-insensitive, comma or semicolon delimited), by
default (the setup's ``[measurements]`` table changes units, names and the
orientation format: :mod:`optcal.files.measurement_format`):
- the limb's joints by name (``q1 … q6``) in degrees (prismatic joints in mm) — required;
- ``x, y, z`` [mm]: measured tool position in the measurer's base frame (measurement files),
  or ``x1, y1, z1, x2, …`` for several markers on the tool body (an empty cell drops
  that marker in that pose);
- ``a, b, c`` [deg]: measured tool orientation, KUKA A/B/C (optional: absent = position-only);
- ``session``: the measuring session of each pose (optional; several values = several
  mountings of the limb, each with its own base frame: :mod:`optcal.identification.sessions`);
- ``fx, fy, fz`` [N] and ``mx, my, mz`` [N·m] (optional): the wrench the measurer applies to
  the limb's tool (force at the tool origin; axes by ``[measurements] wrench_frame``). A row
  with all its wrench cells empty is unloaded; empty or absent moment cells are zero; a row
  with some but not all of ``fx, fy, fz`` is refused;
- anything else (``pose``, ``a1 … a7``, ``pred_x …``) is kept and ignored.
Outputs use ``repr`` floats (full precision).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError, DataError
from optcal.files.atomic_write import write_text_atomic
from optcal.files.csv_numbers import (
    BLOCK_ROWS,
    csv_rows,
    number_block,
    numbered_blocks,
    parse_block,
    plain_column,
    sniff_delimiter,
)
from optcal.files.float_text import format_float
from optcal.files.input_file import input_path, input_text_pieces
from optcal.files.measurement_columns import (
    FORCE_COLUMNS,
    MOMENT_COLUMNS,
    POSITION_COLUMNS,
    check_degrees,
    check_markers,
    check_quaternions,
    check_ranges,
    marker_columns,
    wrench_columns,
    wrench_rows,
)
from optcal.files.measurement_format import DEFAULT_FORMAT, MeasurementFormat
from optcal.files.pose_set import PoseSet
from optcal.files.units import (
    angle_to_rad,
    length_to_m,
    m_to_length,
    matrix_to_orientation,
    orientation_to_matrix,
    pose_to_transform,
    rad_to_angle,
    rad_to_deg,
)

__all__ = [
    "format_float",
    "measurements_text",
    "read_poses",
    "write_measurements",
    "write_pose_list",
]


def read_poses(
    path: str | Path,
    joint_names: Sequence[str],
    require_measurements: bool = False,
    fmt: MeasurementFormat | None = None,
    prismatic: npt.ArrayLike | None = None,
    argument: str = "data",
) -> PoseSet:
    """Read a pose list or measurement file (see the module docstring for columns).

    ``fmt`` is the setup's ``[measurements]`` (default: joints deg, mm, KUKA A/B/C);
    ``prismatic`` (n_joints,) bool marks the joints read as lengths; ``argument`` names ``path``
    in the error when it is not a path.
    """
    p = input_path(path, argument, "a pose list or measurement file (CSV) or a PoseSet")
    text = input_text_pieces(p, "data file", DataError, encoding="utf-8-sig")  # a few MB at a time
    return parse_poses(text, joint_names, require_measurements, source=str(p), fmt=fmt, prismatic=prismatic)


@dataclass(frozen=True)
class _Layout:
    """Which columns of a file's header hold what (file column names, after ``[measurements] columns``).

    ``numeric``: the joint, point and orientation columns, in the order of the values read;
    ``orientation``: the orientation columns when all are present, else empty.
    """

    header: list[str]
    seen: dict[str, int]
    point: list[str]
    markers: list[tuple[str, list[str]]]
    has_xyz: bool
    orientation: list[str]
    numeric: list[str]
    marker_cols: list[str]
    wrench_cols: list[str]


def _header(first: tuple[int, str], source: str) -> tuple[str, list[str], dict[str, int]]:
    """``(delimiter, lower-case column names, name -> index)`` of the header line; duplicates refused."""
    delim = sniff_delimiter(first[1])
    rows = csv_rows([first], delim, source)
    header = [h.strip().lower() for h in rows[0]]
    seen: dict[str, int] = {}
    for k, h in enumerate(header):
        if h in seen:
            raise DataError(
                f"{source}:{first[0]}: duplicate column '{rows[0][k].strip()}' "
                f"(columns {seen[h] + 1} and {k + 1}); header names are case-insensitive"
            )
        seen[h] = k
    return delim, header, seen


def _layout(
    header: list[str],
    seen: dict[str, int],
    joint_names: Sequence[str],
    fmt: MeasurementFormat,
    require_measurements: bool,
    source: str,
) -> _Layout:
    """The file's columns read against the format, with every missing or clashing column refused."""
    joint_cols = [fmt.column(j.lower()) for j in joint_names]
    point = [fmt.column(c) for c in POSITION_COLUMNS]
    clash = sorted(set(joint_cols) & {*point, *(fmt.column(c) for c in fmt.orientation_columns)})
    if clash:
        raise DataError(
            f"{source}: the limb's joint(s) {', '.join(clash)} have the names of measurement columns; rename the "
            f'measurement columns with [measurements] columns = {{ {clash[0]} = "..." }} or rename the joints in the URDF'
        )
    given = [c for c in point if c in seen]
    if given and len(given) < 3:
        raise DataError(
            f"{source}: missing column(s) {', '.join(c for c in point if c not in seen)}; found: {', '.join(header)} "
            f"(give all of {', '.join(point)} for a measurement file, or none of them for a pose list)"
        )
    markers = marker_columns(fmt, seen, source)
    if len(markers) == 1:  # one marker: the measured point, as x, y, z
        point, markers = markers[0][1], []
    has_xyz = all(c in seen for c in point) or bool(markers)
    needed = list(joint_cols) + (point if require_measurements and not markers else [])
    missing = [c for c in needed if c not in seen]
    if missing and require_measurements and "pred_x" in seen and not has_xyz:
        raise DataError(
            f"{source}: this is a pose list (a plan: pred_x … but no measured x, y, z); measure its poses in the "
            "lab (or `optcal simulate` them) and calibrate on the measurement file"
        )
    if missing:
        raise DataError(
            f"{source}: missing column(s) {', '.join(missing)}; found: {', '.join(header)} "
            f"(joints by name, x, y, z or x1, y1, z1, …; {fmt.describe()}; map other names with "
            f'[measurements] columns = {{ x = "..." }})'
        )
    ori_cols = [fmt.column(c) for c in fmt.orientation_columns]
    has_ori = [c in seen for c in ori_cols]
    if any(has_ori) and not all(has_ori):
        raise DataError(
            f"{source}: give all of the orientation columns {', '.join(ori_cols)} or none of them "
            f'(orientation = {fmt.orientation!r}; set [measurements] orientation = "none" to ignore them)'
        )
    orientation = ori_cols if ori_cols and all(has_ori) else []
    numeric = list(joint_cols) + (point if has_xyz and not markers else [])
    numeric += orientation if has_xyz else []
    marker_cols = [c for _, cols in markers for c in cols]
    return _Layout(
        header, seen, point, markers, has_xyz, orientation, numeric, marker_cols, wrench_columns(fmt, seen, source)
    )


def _read_rows(
    blocks: Iterable[tuple[np.ndarray, list[str]]], delim: str, layout: _Layout, source: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray, dict[str, list[str]]]:
    """``(values, marker values, wrench or None, file line of each row, other columns)`` of the data rows,
    read in ``blocks`` of :data:`~optcal.files.csv_numbers.BLOCK_ROWS` lines (bounded memory)."""
    header, seen = layout.header, layout.seen
    used = set(layout.numeric) | set(layout.marker_cols) | set(layout.wrench_cols)
    extra: dict[str, list[str]] = {header[k]: [] for k in range(len(header)) if header[k] not in used}
    parts, wrench_parts, line_no = [], [], []  # line_no: an array per block (a list of 10^6 ints is 36 MB)
    for at, texts in blocks:
        numbers = at.tolist()
        fast = None
        if not layout.marker_cols:  # plain numbers in one C call; anything else cell by cell
            fast = number_block(texts, delim, len(header), [seen[c] for c in layout.numeric])
        if fast is None:
            rows = csv_rows(zip(numbers, texts, strict=True), delim, source)
            parts.append(parse_block(rows, numbers, header, seen, layout.numeric, layout.marker_cols, source))
        else:
            parts.append((fast, np.full((len(texts), 0), np.nan)))
            # plain lines (no quotes): csv's fields are the delimiter's splits
            rows = [t.split(delim) for t in texts] if layout.wrench_cols else []
        if layout.wrench_cols:
            wrench_parts.append(wrench_rows(rows, numbers, layout.wrench_cols, seen, source))
        line_no.append(at)
        for name, cells in extra.items():
            k = seen[name]
            cells.extend(plain_column(texts, delim, k) if fast is not None and not rows else [row[k] for row in rows])
    if not parts:
        raise DataError(f"{source}: the file has a header but no data rows")
    values = np.concatenate([v for v, _ in parts])
    mvalues = np.concatenate([m for _, m in parts])
    wrench = None if not wrench_parts else np.concatenate(wrench_parts)
    return values, mvalues, wrench, np.concatenate(line_no), extra


def _tool_poses(
    values: np.ndarray, p_markers: np.ndarray | None, layout: _Layout, fmt: MeasurementFormat
) -> tuple[np.ndarray | None, bool, np.ndarray | None]:
    """``(T_world_tool (N, 4, 4) or None, has_orientation, the orientation numbers as written or None)``."""
    if not layout.has_xyz:
        return None, False, None
    numeric, point = layout.numeric, layout.point
    if p_markers is not None:  # the markers' columns (layout.markers)
        p_m = p_markers[:, 0]
    else:
        p_m = length_to_m(values[:, numeric.index(point[0]) : numeric.index(point[0]) + 3], fmt.length_unit)
    raw_orientation = None
    if layout.orientation:
        i0 = numeric.index(layout.orientation[0])
        raw_orientation = values[:, i0 : i0 + len(layout.orientation)].copy()
        R = orientation_to_matrix(raw_orientation, fmt.orientation, fmt.angle_unit)
    else:
        R = np.broadcast_to(np.eye(3), (values.shape[0], 3, 3))
    return pose_to_transform(p_m, R), bool(layout.orientation), raw_orientation


def parse_poses(
    text: str | Iterable[str],
    joint_names: Sequence[str],
    require_measurements: bool = False,
    source: str = "<string>",
    fmt: MeasurementFormat | None = None,
    prismatic: npt.ArrayLike | None = None,
) -> PoseSet:
    """Parse CSV text (or its pieces, :func:`optcal.files.csv_numbers.numbered_lines`) into a
    :class:`PoseSet` (arguments as :func:`read_poses`)."""
    fmt = DEFAULT_FORMAT if fmt is None else fmt
    slides = np.zeros(len(joint_names), bool) if prismatic is None else np.asarray(prismatic, bool)
    blocks = numbered_blocks(text, BLOCK_ROWS, first=1)
    head = next(blocks, None)
    first = None if head is None else (int(head[0][0]), head[1][0])
    if first is None:
        raise DataError(
            f"{source}: the file is empty; expected a header row with {', '.join(joint_names)}, x, y, z"
        )
    delim, header, seen = _header(first, source)
    layout = _layout(header, seen, joint_names, fmt, require_measurements, source)
    values, mvalues, wrench, rows_at, extra = _read_rows(blocks, delim, layout, source)
    line_no = np.concatenate([[first[0]], rows_at])  # the file line of the header and of each data row
    q_raw = values[:, : len(joint_names)]
    if fmt.angle_unit == "deg" and not slides.all():
        check_degrees(
            q_raw[:, ~slides], [j for j, s in zip(joint_names, slides, strict=True) if not s], source
        )
    q_rad = np.where(slides, length_to_m(q_raw, fmt.length_unit), angle_to_rad(q_raw, fmt.angle_unit))
    check_ranges(q_rad, slides, joint_names, values, layout.numeric, layout.point, fmt, line_no, source)
    p_markers = None
    if layout.markers:
        p_markers = length_to_m(mvalues.reshape(values.shape[0], len(layout.markers), 3), fmt.length_unit)
        check_markers(p_markers, layout.markers, line_no, source)
    if fmt.orientation == "quaternion" and layout.has_xyz and layout.orientation:
        i0 = layout.numeric.index(layout.orientation[0])
        check_quaternions(values[:, i0 : i0 + 4], layout.orientation, line_no, source)
    T, has_orientation, raw_orientation = _tool_poses(values, p_markers, layout, fmt)
    labels = tuple(extra["pose"]) if "pose" in extra else tuple(str(n) for n in line_no[1:])
    return PoseSet(
        tuple(joint_names),
        q_rad,
        T,
        has_orientation,
        labels,
        source,
        extra,
        p_markers,
        tuple(label for label, _ in layout.markers),
        raw_orientation,
        wrench,
    )


def _csv(header: Sequence[str], columns: Sequence[Sequence[object]]) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(header)
    for row in zip(*columns, strict=True):
        w.writerow(row)
    return out.getvalue()


def write_measurements(
    path: str | Path,
    poses: PoseSet,
    fmt: MeasurementFormat | None = None,
    prismatic: npt.ArrayLike | None = None,
) -> Path:
    """Write a measurement file: ``pose``, joints, positions (or markers), orientation.

    In ``fmt``'s units, orientation format and column names (default: joints deg
    (prismatic mm), x, y, z mm, a, b, c deg); a missing marker is written as empty cells.
    """
    return write_text_atomic(path, measurements_text(poses, fmt, prismatic))


def measurements_text(
    poses: PoseSet,
    fmt: MeasurementFormat | None = None,
    prismatic: npt.ArrayLike | None = None,
    carry: tuple[str, ...] = (),
) -> str:
    """Text of a measurement file (see :func:`write_measurements`); ``carry``: columns of ``poses.extra``
    written as they are (e.g. the measurer's joints of the pose list, as a filled template has them)."""
    if poses.T_world_tool is None:
        raise ArgumentError("poses", "must carry measured tool poses (T_world_tool) to be written as measurements")
    fmt = DEFAULT_FORMAT if fmt is None else fmt
    slides = np.zeros(len(poses.joint_names), bool) if prismatic is None else np.asarray(prismatic, bool)
    q = np.where(slides, m_to_length(poses.q_rad, fmt.length_unit), rad_to_angle(poses.q_rad, fmt.angle_unit))
    header = ["pose", *(fmt.columns.get(j.lower(), j) for j in poses.joint_names)]
    cols = [list(poses.labels or range(1, poses.n_poses + 1))]
    cols += [[format_float(v) for v in q[:, k]] for k in range(q.shape[1])]
    if "session" in poses.extra:  # several measuring sessions (optcal.identification.sessions)
        header.insert(1, "session")
        cols.insert(1, [str(v) for v in poses.extra["session"]])
    if poses.p_markers_m is None:
        xyz = m_to_length(poses.T_world_tool[:, :3, 3], fmt.length_unit)
        header += [fmt.column(c) for c in POSITION_COLUMNS]
        cols += [[format_float(v) for v in xyz[:, k]] for k in range(3)]
    else:
        p = m_to_length(poses.p_markers_m, fmt.length_unit)
        for m, label in enumerate(poses.marker_labels):
            header += [fmt.column(f"{c}{label}") for c in POSITION_COLUMNS]
            cols += [["" if not np.isfinite(v) else format_float(v) for v in p[:, m, k]] for k in range(3)]
    if poses.has_orientation and fmt.orientation != "none":
        ori = matrix_to_orientation(poses.T_world_tool[:, :3, :3], fmt.orientation, fmt.angle_unit)
        header += [fmt.column(c) for c in fmt.orientation_columns]
        cols += [[format_float(v) for v in ori[:, k]] for k in range(ori.shape[1])]
    if poses.wrench is not None:
        header += [fmt.column(c) for c in (*FORCE_COLUMNS, *MOMENT_COLUMNS)]
        cols += [[format_float(v) for v in poses.wrench[:, k]] for k in range(6)]
    for name in (c for c in carry if c in poses.extra and c not in header):
        header.append(name)
        cols.append([str(v) for v in poses.extra[name]])
    return _csv(header, cols)


def write_pose_list(
    path: str | Path,
    joint_names: Sequence[str],
    q_rad: npt.ArrayLike,
    extra_columns: Mapping[str, Sequence[object]] | None = None,
    prismatic: npt.ArrayLike | None = None,
) -> Path:
    """Write a pose list: ``pose``, joints [deg; mm for ``prismatic`` ones], then any extra columns."""
    return write_text_atomic(path, write_pose_list_text(joint_names, q_rad, extra_columns, prismatic))


def write_pose_list_text(
    joint_names: Sequence[str],
    q_rad: npt.ArrayLike,
    extra_columns: Mapping[str, Sequence[object]] | None = None,
    prismatic: npt.ArrayLike | None = None,
) -> str:
    """Text of a pose list (see :func:`write_pose_list`)."""
    q = np.asarray(q_rad, dtype=float)
    slides = np.zeros(q.shape[1], bool) if prismatic is None else np.asarray(prismatic, bool)
    q_deg = np.where(slides, m_to_length(q, "mm"), rad_to_deg(q))  # deg, or mm for a prismatic joint
    header = ["pose", *joint_names]
    cols: list[list[object]] = [list(range(1, q_deg.shape[0] + 1))]
    cols += [[format_float(v) for v in q_deg[:, k]] for k in range(q_deg.shape[1])]
    for name, vals in (extra_columns or {}).items():
        header.append(name)
        cols.append([format_float(float(v)) if isinstance(v, (float, np.floating)) else v for v in vals])
    return _csv(header, cols)
