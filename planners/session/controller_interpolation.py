"""A joint trajectory as a ROS 2 ``joint_trajectory_controller`` plays it: splines between its points.

The controller (ros2_controllers, ``interpolation_method: splines``) samples a
``trajectory_msgs/JointTrajectory`` between consecutive points by what both
points carry:

- positions only: linear in position (constant velocity between the points);
- positions and velocities: the cubic Hermite polynomial through both;
- positions, velocities and accelerations: the quintic through all three.

Before the first point it holds the first point (optcal's trajectories start
where the robot stands, at ``time_from_start`` 0), after the last it holds the
last. A trajectory whose times do not strictly increase, or whose points carry
vectors of the wrong length, is refused, as the controller refuses it.

This is the consumer's view of ``leg_trajectory.yaml``: what a session is
checked against, sampled at the controller's rate (e.g. 1 kHz), and what the
rehearsal drives.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from optcal.errors import DataError

__all__ = [
    "PLAIN_NAME",
    "YAML_WORDS",
    "JointTrajectory",
    "parse_joint_trajectory_yaml",
    "sample_trajectory",
    "written_trajectory",
    "yaml_trajectory",
]

PLAIN_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
"""A joint name written unquoted (and read fast, :func:`written_trajectory`), unless one of :data:`YAML_WORDS`."""
YAML_WORDS = {"y", "yes", "n", "no", "true", "false", "on", "off", "null"}
"""Plain words YAML 1.1 reads as a bool or null (in any case): a joint name among them is written quoted."""
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's safe loader: ~20x faster on long trajectories


@dataclass(frozen=True)
class JointTrajectory:
    """A joint trajectory's points. ``P`` points, ``n`` joints; SI (rad, rad/s, rad/s², s)."""

    joint_names: tuple[str, ...]
    t_s: np.ndarray
    """(P,) ``time_from_start`` of each point [s], strictly increasing."""
    positions: np.ndarray
    """(P, n) [rad]."""
    velocities: np.ndarray | None = None
    """(P, n) [rad/s], or None when the points carry none."""
    accelerations: np.ndarray | None = None
    """(P, n) [rad/s²], or None."""

    def __post_init__(self) -> None:
        n_points, n = self.positions.shape
        if self.t_s.shape != (n_points,) or n_points < 1 or len(self.joint_names) != n:
            raise DataError(
                f"a joint trajectory needs one time per point and one name per joint: {self.t_s.shape[0]} times, "
                f"{n_points} points of {n} positions, {len(self.joint_names)} joint names"
            )
        bad = np.flatnonzero(np.diff(self.t_s) <= 0)
        if bad.size:
            k = int(bad[0])
            raise DataError(
                f"point {k + 2} of the joint trajectory is not later than point {k + 1} "
                f"({self.t_s[k + 1]:.9g} s after {self.t_s[k]:.9g} s): time_from_start must strictly increase"
            )
        for name, arr in (("velocities", self.velocities), ("accelerations", self.accelerations)):
            if arr is not None and arr.shape != self.positions.shape:
                raise DataError(f"the trajectory's {name} must have one value per joint at every point")
        if self.accelerations is not None and self.velocities is None:
            raise DataError("a trajectory with accelerations needs velocities too")

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])


def _as_matrix(points: list[dict[str, Any]], key: str, n: int) -> np.ndarray | None:
    rows = [p.get(key) or [] for p in points]
    if all(len(r) == 0 for r in rows):
        return None
    for k, r in enumerate(rows):
        if len(r) != n:
            raise DataError(f"point {k + 1} of the joint trajectory has {len(r)} {key} for {n} joints")
    return np.asarray(rows, dtype=float)


def parse_joint_trajectory_yaml(text: str) -> JointTrajectory:
    """A ``trajectory_msgs/JointTrajectory`` in YAML (as ``optcal plan`` writes ``leg_trajectory.yaml``).

    A text in the layout optcal writes is read by
    :func:`written_trajectory` (the same numbers, 15-20x faster), any other as YAML."""
    written = written_trajectory(text)
    return written if written is not None else yaml_trajectory(text)


def yaml_trajectory(text: str) -> JointTrajectory:
    """:func:`parse_joint_trajectory_yaml` of any text, through PyYAML."""
    try:
        doc = yaml.load(text, Loader=_LOADER)
    except yaml.YAMLError as err:
        raise DataError(f"the joint trajectory is not valid YAML: {err}") from err
    if not isinstance(doc, dict) or not isinstance(doc.get("points"), list) or not doc["points"]:
        raise DataError("a joint trajectory needs 'joint_names' and a non-empty list 'points'")
    names = tuple(str(n) for n in doc.get("joint_names") or ())
    points = doc["points"]
    pos = _as_matrix(points, "positions", len(names))
    if pos is None:
        raise DataError("the joint trajectory's points carry no positions")
    t = []
    for k, p in enumerate(points):
        tfs = p.get("time_from_start")
        if not isinstance(tfs, dict) or "sec" not in tfs:
            raise DataError(f"point {k + 1} of the joint trajectory has no time_from_start {{sec, nanosec}}")
        t.append(int(tfs["sec"]) + int(tfs.get("nanosec", 0)) * 1e-9)
    return JointTrajectory(
        names,
        np.asarray(t),
        pos,
        _as_matrix(points, "velocities", len(names)),
        _as_matrix(points, "accelerations", len(names)),
    )


def sample_trajectory(traj: JointTrajectory, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration the controller commands at the times ``t_s`` (M,).

    Returns three (M, n) arrays [rad, rad/s, rad/s²]. Outside ``[t_0, t_end]``
    the nearest end point is held (zero velocity and acceleration).
    """
    t_s = np.asarray(t_s, dtype=float)
    P, n = traj.positions.shape
    q = np.empty((t_s.size, n))
    qd = np.zeros((t_s.size, n))
    qdd = np.zeros((t_s.size, n))
    before = t_s <= traj.t_s[0]
    after = t_s >= traj.t_s[-1]
    q[before] = traj.positions[0]
    q[after] = traj.positions[-1]
    inside = ~(before | after)
    if not inside.any():
        return q, qd, qdd
    tt = t_s[inside]
    k = np.clip(np.searchsorted(traj.t_s, tt, side="right") - 1, 0, P - 2)
    T = (traj.t_s[k + 1] - traj.t_s[k])[:, None]
    s = (tt - traj.t_s[k])[:, None]
    p0, p1 = traj.positions[k], traj.positions[k + 1]
    if traj.velocities is None:
        v = (p1 - p0) / T
        q[inside], qd[inside] = p0 + v * s, v
        return q, qd, qdd
    v0, v1 = traj.velocities[k], traj.velocities[k + 1]
    if traj.accelerations is None:
        c2 = (-3 * p0 + 3 * p1 - 2 * v0 * T - v1 * T) / T**2
        c3 = (2 * p0 - 2 * p1 + v0 * T + v1 * T) / T**3
        q[inside] = p0 + v0 * s + c2 * s**2 + c3 * s**3
        qd[inside] = v0 + 2 * c2 * s + 3 * c3 * s**2
        qdd[inside] = 2 * c2 + 6 * c3 * s
        return q, qd, qdd
    a0, a1 = traj.accelerations[k], traj.accelerations[k + 1]
    h = p1 - p0
    c3 = (20 * h - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    c4 = (-30 * h + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    c5 = (12 * h - 6 * (v1 + v0) * T + (a1 - a0) * T**2) / (2 * T**5)
    q[inside] = p0 + v0 * s + 0.5 * a0 * s**2 + c3 * s**3 + c4 * s**4 + c5 * s**5
    qd[inside] = v0 + a0 * s + 3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4
    qdd[inside] = a0 + 6 * c3 * s + 12 * c4 * s**2 + 20 * c5 * s**3
    return q, qd, qdd


# a point or an exponent in every number: YAML 1.1 reads "-0" as the integer 0, which numpy makes +0.0, not -0.0
_NUMBER = r"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+(?:[eE][-+]?[0-9]+)?|[eE][-+]?[0-9]+)"
_VECTOR = rf"\[({_NUMBER}(?:, {_NUMBER})*)\]"
_HEAD = re.compile(rf"header:\n  frame_id: ''\njoint_names:\n((?:  - {PLAIN_NAME}\n)+)points:\n")
_POINT = re.compile(
    rf"  - positions: {_VECTOR}\n(?:    velocities: {_VECTOR}\n)?(?:    accelerations: {_VECTOR}\n)?"
    r"    time_from_start: \{sec: (0|[1-9][0-9]*), nanosec: (0|[1-9][0-9]*)\}\n"
)


def written_trajectory(text: str) -> JointTrajectory | None:
    """The trajectory of a text in exactly the layout optcal writes
    (:func:`~optcal.planners.session.trajectory_yaml.joint_trajectory_yaml`), the numbers as PyYAML and
    numpy read them (each decimal correctly rounded, as ``float`` does); None for any other text (the caller
    reads it as YAML): other names (quoted, or YAML 1.1 words), numbers, spacing, comments or fields, or
    points that do not all carry the same fields, or vectors of other lengths than the names."""
    head = _HEAD.match(text)
    if head is None:
        return None
    names = tuple(line[4:] for line in head.group(1).splitlines())
    if any(n.lower() in YAML_WORDS for n in names):
        return None
    at, found = head.end(), []
    for m in _POINT.finditer(text, at):
        if m.start() != at:
            return None
        found.append(m)
        at = m.end()
    if not found or at != len(text):
        return None
    if any((m.group(2) is None) != (found[0].group(2) is None) or (m.group(3) is None) != (found[0].group(3) is None)
           for m in found):
        return None
    n, fields = len(names), {}
    for i in (1, 2, 3):
        if found[0].group(i) is None:
            continue
        if any(m.group(i).count(", ") != n - 1 for m in found):
            return None
        fields[i] = np.array([float(v) for m in found for v in m.group(i).split(", ")]).reshape(len(found), n)
    t = np.array([int(m.group(4)) + int(m.group(5)) * 1e-9 for m in found])
    return JointTrajectory(names, t, fields[1], fields.get(2), fields.get(3))
