"""A set of limb poses: encoder readings, with or without the measured tool poses, and what they carry.

Read from a pose list or measurement file by :mod:`optcal.files.measurement_file`; the
queries here (identical rows, readings outside the joint limits) are the checks a job
runs on it before a fit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from optcal.errors import DataError
from optcal.files.units import rad_to_deg

__all__ = ["PoseSet", "duplicate_rows", "outside_limits"]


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
    extra: dict[str, list[str]] = field(default_factory=dict)
    p_markers_m: np.ndarray | None = None
    marker_labels: tuple[str, ...] = ()
    orientation_values: np.ndarray | None = None
    wrench: np.ndarray | None = None

    @property
    def n_poses(self) -> int:
        return self.q_rad.shape[0]

    @property
    def measured_T_world_tool(self) -> np.ndarray:
        """``T_world_tool`` (N, 4, 4) of measured poses; :class:`~optcal.errors.DataError` for a pose
        list without measurements."""
        if self.T_world_tool is None:
            raise DataError(f"{self.source}: needs measured poses (columns x, y, z, and a, b, c)")
        return self.T_world_tool

    def subset(self, index: npt.ArrayLike) -> PoseSet:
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


def outside_limits(
    poses: PoseSet, lower_rad: npt.ArrayLike, upper_rad: npt.ArrayLike, tol_rad: float = 1e-9
) -> list[str]:
    """One line per pose and joint outside ``[lower, upper]`` (for warnings or ``--strict``)."""
    lines = []
    q = poses.q_rad
    lower_rad, upper_rad = np.asarray(lower_rad), np.asarray(upper_rad)
    bad = (q < lower_rad - tol_rad) | (q > upper_rad + tol_rad)
    for i, k in zip(*np.nonzero(bad), strict=True):
        label = poses.labels[i] if poses.labels else str(i + 1)
        lines.append(
            f"{poses.source}: pose {label}: {poses.joint_names[k]} = {rad_to_deg(q[i, k]):.4g} deg is outside "
            f"the joint limits [{rad_to_deg(lower_rad[k]):.4g}, {rad_to_deg(upper_rad[k]):.4g}] deg"
        )
    return lines
