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
import itertools
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from optcal.errors import ArgumentError, DataError
from optcal.files.atomic_write import write_text_atomic
from optcal.files.input_file import read_input_text
from optcal.files.measurement_format import DEFAULT_FORMAT, MeasurementFormat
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
    "PoseSet",
    "duplicate_rows",
    "format_float",
    "measurements_text",
    "read_poses",
    "write_measurements",
    "write_pose_list",
]

_POSITION = ("x", "y", "z")
_FORCE = ("fx", "fy", "fz")
_MOMENT = ("mx", "my", "mz")
_MAX_MARKERS = 99


@dataclass(frozen=True)
class PoseSet:
    """Poses of a limb, with or without measured tool poses.

    Attributes:
        joint_names: the limb's joints, in chain order.
        q_rad: (N, n_joints) encoder readings [rad].
        T_world_tool: (N, 4, 4) measured tool poses in the iiwa base frame, or None (a plan).
        has_orientation: whether the measurements carry orientation (a, b, c).
        labels: pose identifiers (the ``pose`` column, else the file line number).
        source: file name for messages.
        extra: other columns, kept verbatim (name -> values).
        p_markers_m: (N, K, 3) measured positions of K >= 2 markers on the tool body [m],
            NaN where a marker is missing in a pose; None for one measured point
            (then ``T_world_tool`` holds it). With markers, ``T_world_tool`` holds the
            measured orientation and the first marker's position.
        marker_labels: (K,) the markers' numbers as text (``"1"``, ``"2"``, …).
        orientation_values: (N, 3 or 4) the file's orientation numbers as written (for the
            checks of the declared convention: angles cannot be re-read from matrices), or None.
        wrench: (N, 6) ``[fx, fy, fz, mx, my, mz]`` [N, N·m] applied to the tool (zero rows
            unloaded), or None (no wrench columns).
    """

    joint_names: tuple[str, ...]
    q_rad: np.ndarray
    T_world_tool: np.ndarray | None = None
    has_orientation: bool = False
    labels: tuple[str, ...] = ()
    source: str = "<memory>"
    extra: dict = field(default_factory=dict)
    p_markers_m: np.ndarray | None = None
    marker_labels: tuple[str, ...] = ()
    orientation_values: np.ndarray | None = None
    wrench: np.ndarray | None = None

    @property
    def n_poses(self) -> int:
        return self.q_rad.shape[0]

    def subset(self, index) -> PoseSet:
        idx = np.asarray(index)
        return PoseSet(
            self.joint_names,
            self.q_rad[idx],
            None if self.T_world_tool is None else self.T_world_tool[idx],
            self.has_orientation,
            tuple(np.asarray(self.labels, dtype=object)[idx]) if self.labels else (),
            self.source,
            {k: [v[i] for i in np.atleast_1d(idx)] for k, v in self.extra.items()},
            None if self.p_markers_m is None else self.p_markers_m[idx],
            self.marker_labels,
            None if self.orientation_values is None else self.orientation_values[idx],
            None if self.wrench is None else self.wrench[idx],
        )


def format_float(v: float) -> str:
    """Shortest round-trip representation of a float."""
    return repr(float(v))


def _sniff_delimiter(header: str) -> str:
    return ";" if header.count(";") > header.count(",") else ","


_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\Z")  # what a CSV number looks like: no 1_5
# beyond these no robot reads: a typo (1e300), not a unit mistake (the convention check names those)
MAX_JOINT_READING = {"angle": np.deg2rad(1e5), "length": 1e4}  # [rad], [m]
MAX_POSITION_M = 1e5  # measured positions [m]


def _parse_float(text: str, source: str, line: int, column: str) -> float:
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


_BLOCK_ROWS = 50_000  # data rows parsed at a time
_SPLIT_CHARS = 1 << 22  # characters split into lines at a time
_NUMBER_TEXT = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_NUMBERS = re.compile(rf"(?:{_NUMBER_TEXT}\n)*{_NUMBER_TEXT}\Z")  # a column of numbers, one per line


def _csv_rows(lines, delim: str, source: str) -> list[list[str]]:
    try:
        return list(csv.reader(io.StringIO("\n".join(ln for _, ln in lines)), delimiter=delim))
    except csv.Error as err:
        raise DataError(f"{source}: not a readable CSV file ({err}); one pose per row, numbers only") from None


def _column(cells: list[str]) -> np.ndarray | None:
    """The column's numbers when every cell is a finite number (one regex over the column), else None."""
    if not cells or not _NUMBERS.match("\n".join(cells)):
        return None
    v = np.array(cells, dtype=float)
    return v if np.isfinite(v).all() else None


def _numbered_lines(text: str) -> Iterator[tuple[int, str]]:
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


def _parse_block(block, line_no, header, seen, numeric, marker_cols, source) -> tuple[np.ndarray, np.ndarray]:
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
            v = _column([row[seen[col]].strip() for row in block])
            if v is None:
                ok = False
                break
            values[:, k] = v
        for k, col in enumerate(marker_cols if ok else []):
            cells = [row[seen[col]].strip() for row in block]
            given = [i for i, c in enumerate(cells) if c]
            v = _column([cells[i] for i in given]) if given else np.zeros(0)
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
            values[r, k] = _parse_float(row[seen[col]].strip(), source, line, col)
        for k, col in enumerate(marker_cols):
            cell = row[seen[col]].strip()
            if cell:  # an empty cell drops that marker in this pose
                mvalues[r, k] = _parse_float(cell, source, line, col)
    return values, mvalues


def read_poses(
    path,
    joint_names,
    require_measurements: bool = False,
    fmt: MeasurementFormat | None = None,
    prismatic=None,
) -> PoseSet:
    """Read a pose list or measurement file (see the module docstring for columns).

    ``fmt`` is the setup's ``[measurements]`` (default: joints deg, mm, KUKA A/B/C);
    ``prismatic`` (n_joints,) bool marks the joints read as lengths.
    """
    p = Path(path)
    text = read_input_text(p, "data file", DataError, encoding="utf-8-sig")
    return parse_poses(text, joint_names, require_measurements, source=str(p), fmt=fmt, prismatic=prismatic)


def _marker_columns(fmt: MeasurementFormat, seen: dict, source: str) -> list[tuple[str, list[str]]]:
    """``[(label, [file x, y, z columns])]`` of the markers to read (empty: none present)."""
    present = [k for k in range(1, _MAX_MARKERS + 1) if all(fmt.column(f"{c}{k}") in seen for c in _POSITION)]
    if fmt.markers is None:
        use = present
    else:
        missing = [k for k in fmt.markers if k not in present]
        if missing:
            k = missing[0]
            raise DataError(
                f"{source}: [measurements] markers names marker {k}, but the file has no columns "
                f"{', '.join(fmt.column(f'{c}{k}') for c in _POSITION)}; markers present: "
                f"{', '.join(map(str, present)) or 'none'}"
            )
        use = list(fmt.markers)
    return [(str(k), [fmt.column(f"{c}{k}") for c in _POSITION]) for k in use]


def parse_poses(
    text: str,
    joint_names,
    require_measurements: bool = False,
    source="<string>",
    fmt: MeasurementFormat | None = None,
    prismatic=None,
) -> PoseSet:
    """Parse CSV text into a :class:`PoseSet` (arguments as :func:`read_poses`)."""
    fmt = DEFAULT_FORMAT if fmt is None else fmt
    slides = np.zeros(len(joint_names), bool) if prismatic is None else np.asarray(prismatic, bool)
    lines = _numbered_lines(text)
    first = next(lines, None)
    if first is None:
        raise DataError(
            f"{source}: the file is empty; expected a header row with {', '.join(joint_names)}, x, y, z"
        )
    line_no = [first[0]]  # the file line of the header and of each data row
    delim = _sniff_delimiter(first[1])
    rows = _csv_rows([first], delim, source)
    header = [h.strip().lower() for h in rows[0]]
    seen: dict[str, int] = {}
    for k, h in enumerate(header):
        if h in seen:
            raise DataError(
                f"{source}:{line_no[0]}: duplicate column '{rows[0][k].strip()}' "
                f"(columns {seen[h] + 1} and {k + 1}); header names are case-insensitive"
            )
        seen[h] = k
    joint_cols = [fmt.column(j.lower()) for j in joint_names]
    point = [fmt.column(c) for c in _POSITION]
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
    markers = _marker_columns(fmt, seen, source)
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
    numeric = list(joint_cols) + (point if has_xyz and not markers else [])
    numeric += ori_cols if ori_cols and all(has_ori) and has_xyz else []
    marker_cols = [c for _, cols in markers for c in cols]
    wrench_cols = _wrench_columns(fmt, seen, source)
    used = set(numeric) | set(marker_cols) | set(wrench_cols)
    extra: dict[str, list[str]] = {header[k]: [] for k in range(len(header)) if header[k] not in used}
    parts, wrench_parts = [], []
    while block := list(itertools.islice(lines, _BLOCK_ROWS)):  # blocks of rows: bounded memory
        rows = _csv_rows(block, delim, source)
        numbers = [n for n, _ in block]
        parts.append(_parse_block(rows, numbers, header, seen, numeric, marker_cols, source))
        if wrench_cols:
            wrench_parts.append(_wrench_rows(rows, numbers, wrench_cols, seen, source))
        line_no += numbers
        for name, cells in extra.items():
            k = seen[name]
            cells.extend(row[k] for row in rows)
    if not parts:
        raise DataError(f"{source}: the file has a header but no data rows")
    values = np.concatenate([v for v, _ in parts])
    mvalues = np.concatenate([m for _, m in parts])
    del parts
    n_body = values.shape[0]
    n_j = len(joint_names)
    q_raw = values[:, :n_j]
    if fmt.angle_unit == "deg" and not slides.all():
        _check_degrees(
            q_raw[:, ~slides], [j for j, s in zip(joint_names, slides, strict=True) if not s], source
        )
    q_rad = np.where(slides, length_to_m(q_raw, fmt.length_unit), angle_to_rad(q_raw, fmt.angle_unit))
    _check_ranges(q_rad, slides, joint_names, values, numeric, point, fmt, line_no, source)
    p_markers = None
    if markers:
        p_markers = length_to_m(mvalues.reshape(n_body, len(markers), 3), fmt.length_unit)
        _check_markers(p_markers, markers, line_no, source)
    T = None
    has_orientation = False
    raw_orientation = None
    if has_xyz:
        if markers:
            p_m = p_markers[:, 0]
        else:
            p_m = length_to_m(
                values[:, numeric.index(point[0]) : numeric.index(point[0]) + 3], fmt.length_unit
            )
        if ori_cols and all(has_ori):
            has_orientation = True
            i0 = numeric.index(ori_cols[0])
            raw_orientation = values[:, i0 : i0 + len(ori_cols)].copy()
            R = orientation_to_matrix(raw_orientation, fmt.orientation, fmt.angle_unit)
        else:
            R = np.broadcast_to(np.eye(3), (n_body, 3, 3))
        T = pose_to_transform(p_m, R)
    wrench = None if not wrench_parts else np.concatenate(wrench_parts)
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
        tuple(label for label, _ in markers),
        raw_orientation,
        wrench,
    )


def _wrench_columns(fmt: MeasurementFormat, seen: dict, source: str) -> list[str]:
    """The file's wrench columns (empty: unloaded), checked all-or-none (rules: the module docstring)."""
    force = [fmt.column(c) for c in _FORCE]
    moment = [fmt.column(c) for c in _MOMENT]
    for group in (force, moment):
        present = [c in seen for c in group]
        if any(present) and not all(present):
            raise DataError(
                f"{source}: give all of the wrench columns {', '.join(group)} or none of them "
                f"(missing: {', '.join(c for c, p in zip(group, present, strict=True) if not p)})"
            )
    has_force, has_moment = force[0] in seen, moment[0] in seen
    if has_moment and not has_force:
        raise DataError(
            f"{source}: the moment columns {', '.join(moment)} need the force columns "
            f"{', '.join(force)} too (write 0 for no force)"
        )
    return force + (moment if has_moment else []) if has_force else []


def _wrench_rows(rows, numbers, cols: list[str], seen: dict, source: str) -> np.ndarray:
    """(rows, 6) wrench of a block of rows [N, N·m]: an all-empty row is unloaded, a moment missing is 0."""
    w = np.zeros((len(rows), 6))
    for r, row in enumerate(rows):
        line = numbers[r]
        cells = [row[seen[c]].strip() for c in cols]
        if not any(cells):
            continue  # unloaded
        for k, (col, cell) in enumerate(zip(cols, cells, strict=True)):
            if not cell and k < 3:
                raise DataError(
                    f"{source}:{line}: column '{col}' is empty but the row has a wrench; give all of "
                    f"{', '.join(cols[:3])} (0 for none), or leave every wrench cell empty for an unloaded pose"
                )
            if cell:
                w[r, k] = _parse_float(cell, source, line, col)
    return w


def _check_markers(p: np.ndarray, markers, line_no, source: str) -> None:
    """Refuse a pose with no marker and markers whose columns are identical."""
    seen = np.all(np.isfinite(p), axis=2)
    partial = np.any(np.isfinite(p), axis=2) & ~seen
    if partial.any():
        r, k = np.argwhere(partial)[0]
        raise DataError(
            f"{source}:{line_no[r + 1]}: marker {markers[k][0]} has some of {', '.join(markers[k][1])} "
            "empty; leave all three empty to drop the marker in this pose, or fill them"
        )
    none = np.flatnonzero(~seen.any(axis=1))
    if none.size:
        raise DataError(
            f"{source}:{line_no[none[0] + 1]}: no marker measured in this pose; remove the row "
            "(or fill a marker's x, y, z)"
        )
    for a in range(len(markers)):
        for b in range(a + 1, len(markers)):
            both = seen[:, a] & seen[:, b]
            if both.any() and np.array_equal(p[both, a], p[both, b]):
                raise DataError(
                    f"{source}: markers {markers[a][0]} and {markers[b][0]} have identical columns "
                    f"({', '.join(markers[a][1])} = {', '.join(markers[b][1])} in every pose): a copied "
                    f"column? Keep one: [measurements] markers = "
                    f"[{', '.join(m for m, _ in markers if m != markers[b][0])}]"
                )


def _check_ranges(q_rad, slides, joint_names, values, numeric, point, fmt, line_no, source) -> None:
    """Refuse joint readings and positions far beyond any robot (1e300°, a position of 1e9 mm)."""
    bound = np.where(slides, MAX_JOINT_READING["length"], MAX_JOINT_READING["angle"])
    bad = np.argwhere(np.abs(q_rad) > bound)
    if bad.size:
        r, k = bad[0]
        limit = "10 km" if slides[k] else "1e5 deg"
        raise DataError(
            f"{source}:{line_no[r + 1]}: {joint_names[k]} = {q_rad[r, k]:.4g} (SI) is beyond ±{limit}: a typo or "
            f"a unit mistake (the file's units: {fmt.describe()})"
        )
    if point[0] in numeric:
        i0 = numeric.index(point[0])
        p_m = length_to_m(values[:, i0 : i0 + 3], fmt.length_unit)
        bad = np.argwhere(np.abs(p_m) > MAX_POSITION_M)
        if bad.size:
            r, k = bad[0]
            raise DataError(
                f"{source}:{line_no[r + 1]}: {point[k]} is {p_m[r, k]:.4g} m from the measurer's base, beyond "
                f"{MAX_POSITION_M:g} m: a typo or a unit mistake (the file's units: {fmt.describe()})"
            )


def duplicate_rows(poses: PoseSet) -> list[tuple[str, str]]:
    """Pairs of pose labels whose rows are identical (joints and measurements): copies, not measurements."""
    parts = [poses.q_rad]
    if poses.T_world_tool is not None:
        parts.append(poses.T_world_tool.reshape(poses.n_poses, -1))
    if poses.p_markers_m is not None:
        parts.append(np.nan_to_num(poses.p_markers_m.reshape(poses.n_poses, -1), nan=np.inf))
    rows = np.ascontiguousarray(np.hstack(parts))
    first: dict[bytes, int] = {}
    labels = poses.labels or tuple(str(i + 1) for i in range(poses.n_poses))
    pairs = []
    for i, row in enumerate(rows):
        key = row.tobytes()
        if key in first:
            pairs.append((labels[first[key]], labels[i]))
        else:
            first[key] = i
    return pairs


def _check_degrees(q_deg: np.ndarray, joint_names, source: str) -> None:
    """Refuse joint columns that look like radians (all values within ±π, several joints moving)."""
    if q_deg.shape[0] < 3:
        return
    spans = q_deg.max(axis=0) - q_deg.min(axis=0)
    if np.abs(q_deg).max() <= np.pi + 1e-9 and np.count_nonzero(spans > 0.1) >= 2:
        raise DataError(
            f"{source}: the joint columns {', '.join(joint_names)} look like radians (all within "
            f'±π) but are read in degrees; set [measurements] angle_unit = "rad" in the setup (or multiply by 180/π)'
        )


def _csv(header, columns) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(header)
    for row in zip(*columns, strict=True):
        w.writerow(row)
    return out.getvalue()


def write_measurements(path, poses: PoseSet, fmt: MeasurementFormat | None = None, prismatic=None) -> Path:
    """Write a measurement file: ``pose``, joints, positions (or markers), orientation.

    In ``fmt``'s units, orientation format and column names (default: joints deg
    (prismatic mm), x, y, z mm, a, b, c deg); a missing marker is written as empty cells.
    """
    return write_text_atomic(path, measurements_text(poses, fmt, prismatic))


def measurements_text(poses: PoseSet, fmt: MeasurementFormat | None = None, prismatic=None, carry=()) -> str:
    """Text of a measurement file (see :func:`write_measurements`); ``carry``: columns of ``poses.extra``
    written as they are (e.g. the measurer's joints of the pose list, as a filled template has them)."""
    if poses.T_world_tool is None:
        raise ArgumentError("write_measurements needs measured tool poses")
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
        header += [fmt.column(c) for c in _POSITION]
        cols += [[format_float(v) for v in xyz[:, k]] for k in range(3)]
    else:
        p = m_to_length(poses.p_markers_m, fmt.length_unit)
        for m, label in enumerate(poses.marker_labels):
            header += [fmt.column(f"{c}{label}") for c in _POSITION]
            cols += [["" if not np.isfinite(v) else format_float(v) for v in p[:, m, k]] for k in range(3)]
    if poses.has_orientation and fmt.orientation != "none":
        ori = matrix_to_orientation(poses.T_world_tool[:, :3, :3], fmt.orientation, fmt.angle_unit)
        header += [fmt.column(c) for c in fmt.orientation_columns]
        cols += [[format_float(v) for v in ori[:, k]] for k in range(ori.shape[1])]
    if poses.wrench is not None:
        header += [fmt.column(c) for c in (*_FORCE, *_MOMENT)]
        cols += [[format_float(v) for v in poses.wrench[:, k]] for k in range(6)]
    for name in (c for c in carry if c in poses.extra and c not in header):
        header.append(name)
        cols.append([str(v) for v in poses.extra[name]])
    return _csv(header, cols)


def write_pose_list(path, joint_names, q_rad, extra_columns: dict | None = None, prismatic=None) -> Path:
    """Write a pose list: ``pose``, joints [deg; mm for ``prismatic`` ones], then any extra columns."""
    return write_text_atomic(path, write_pose_list_text(joint_names, q_rad, extra_columns, prismatic))


def write_pose_list_text(joint_names, q_rad, extra_columns: dict | None = None, prismatic=None) -> str:
    """Text of a pose list (see :func:`write_pose_list`)."""
    q = np.asarray(q_rad, dtype=float)
    slides = np.zeros(q.shape[1], bool) if prismatic is None else np.asarray(prismatic, bool)
    q_deg = np.where(slides, m_to_length(q, "mm"), rad_to_deg(q))  # deg, or mm for a prismatic joint
    header = ["pose", *joint_names]
    cols = [list(range(1, q_deg.shape[0] + 1))]
    cols += [[format_float(v) for v in q_deg[:, k]] for k in range(q_deg.shape[1])]
    for name, vals in (extra_columns or {}).items():
        header.append(name)
        cols.append([format_float(v) if isinstance(v, (float, np.floating)) else v for v in vals])
    return _csv(header, cols)


def outside_limits(poses: PoseSet, lower_rad, upper_rad, tol_rad: float = 1e-9) -> list[str]:
    """One line per pose and joint outside ``[lower, upper]`` (for warnings or ``--strict``)."""
    lines = []
    q = poses.q_rad
    bad = (q < np.asarray(lower_rad) - tol_rad) | (q > np.asarray(upper_rad) + tol_rad)
    for i, k in zip(*np.nonzero(bad), strict=True):
        label = poses.labels[i] if poses.labels else str(i + 1)
        lines.append(
            f"{poses.source}: pose {label}: {poses.joint_names[k]} = {rad_to_deg(q[i, k]):.4g} deg is outside "
            f"the joint limits [{rad_to_deg(lower_rad[k]):.4g}, {rad_to_deg(upper_rad[k]):.4g}] deg"
        )
    return lines
