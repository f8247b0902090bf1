"""The columns of a measurement file beyond the joints: markers and wrench, and the checks of what they hold.

Markers: ``x1, y1, z1, x2, …`` (an empty cell drops that marker in that pose). Wrench:
``fx, fy, fz`` [N] with optional ``mx, my, mz`` [N·m], all-or-none per group. The checks
refuse what no robot reads: joint readings beyond ten thousand turns, positions beyond
100 km, joint columns in radians read as degrees, copied marker columns.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from optcal.errors import DataError
from optcal.files.csv_numbers import parse_float
from optcal.files.measurement_format import MeasurementFormat
from optcal.files.units import length_to_m

__all__ = [
    "FORCE_COLUMNS",
    "MAX_JOINT_READING",
    "MAX_POSITION_M",
    "MOMENT_COLUMNS",
    "POSITION_COLUMNS",
    "check_degrees",
    "check_markers",
    "check_ranges",
    "marker_columns",
    "wrench_columns",
    "wrench_rows",
]

POSITION_COLUMNS = ("x", "y", "z")
FORCE_COLUMNS = ("fx", "fy", "fz")
MOMENT_COLUMNS = ("mx", "my", "mz")
_MAX_MARKERS = 99
# beyond these no robot reads: a typo (1e300), not a unit mistake (the convention check names those)
MAX_JOINT_READING = {"angle": np.deg2rad(1e5), "length": 1e4}  # [rad], [m]
MAX_POSITION_M = 1e5  # measured positions [m]


def marker_columns(
    fmt: MeasurementFormat, seen: Mapping[str, int], source: str
) -> list[tuple[str, list[str]]]:
    """``[(label, [file x, y, z columns])]`` of the markers to read (empty: none present)."""
    present = [k for k in range(1, _MAX_MARKERS + 1) if all(fmt.column(f"{c}{k}") in seen for c in POSITION_COLUMNS)]
    if fmt.markers is None:
        use = present
    else:
        missing = [k for k in fmt.markers if k not in present]
        if missing:
            k = missing[0]
            raise DataError(
                f"{source}: [measurements] markers names marker {k}, but the file has no columns "
                f"{', '.join(fmt.column(f'{c}{k}') for c in POSITION_COLUMNS)}; markers present: "
                f"{', '.join(map(str, present)) or 'none'}"
            )
        use = list(fmt.markers)
    return [(str(k), [fmt.column(f"{c}{k}") for c in POSITION_COLUMNS]) for k in use]


def wrench_columns(fmt: MeasurementFormat, seen: Mapping[str, int], source: str) -> list[str]:
    """The file's wrench columns (empty: unloaded), checked all-or-none (rules: the module docstring)."""
    force = [fmt.column(c) for c in FORCE_COLUMNS]
    moment = [fmt.column(c) for c in MOMENT_COLUMNS]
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


def wrench_rows(
    rows: Sequence[Sequence[str]],
    numbers: Sequence[int],
    cols: list[str],
    seen: Mapping[str, int],
    source: str,
) -> np.ndarray:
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
                w[r, k] = parse_float(cell, source, line, col)
    return w


def check_markers(
    p: np.ndarray, markers: Sequence[tuple[str, list[str]]], line_no: Sequence[int], source: str
) -> None:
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


def check_ranges(
    q_rad: np.ndarray,
    slides: np.ndarray,
    joint_names: Sequence[str],
    values: np.ndarray,
    numeric: Sequence[str],
    point: Sequence[str],
    fmt: MeasurementFormat,
    line_no: Sequence[int],
    source: str,
) -> None:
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


def check_degrees(q_deg: np.ndarray, joint_names: Sequence[str], source: str) -> None:
    """Refuse joint columns that look like radians (all values within ±π, several joints moving)."""
    if q_deg.shape[0] < 3:
        return
    spans = q_deg.max(axis=0) - q_deg.min(axis=0)
    if np.abs(q_deg).max() <= np.pi + 1e-9 and np.count_nonzero(spans > 0.1) >= 2:
        raise DataError(
            f"{source}: the joint columns {', '.join(joint_names)} look like radians (all within "
            f'±π) but are read in degrees; set [measurements] angle_unit = "rad" in the setup (or multiply by 180/π)'
        )
