"""Files of a runnable session, for the lab and its robots.

- ``session.csv``: one row per waypoint (the check's grid plus the time law's
  phase ends): ``t_s``, the limb's joints and the measurer's ``a1 … a7`` [deg],
  and ``measure`` (the label of the row measured there: the pose's, ``k.1``,
  ``k.2`` … for its loaded measurements; empty elsewhere). A measuring row is
  followed, one dwell later, by the same joints (the next measurement or the
  next move's start).
- ``leg_trajectory.yaml``: the limb's path as a ROS 2
  ``trajectory_msgs/JointTrajectory`` in YAML (``joint_names``, ``points`` with
  ``positions`` [rad], ``velocities`` [rad/s], ``accelerations`` [rad/s²] and
  ``time_from_start {sec, nanosec}``): the same points and times as
  ``session.csv``, the time law's rates, zero at every dwell; with
  accelerations given a ``joint_trajectory_controller`` interpolates quintics
  (:mod:`optcal.planners.session.controller_interpolation` plays it so).
- ``measurements_template.csv``: the rows to measure in order (``pose`` label,
  the planned joints of both robots, and with planned loads the wrench to apply
  ``fx … mz`` [N, N·m] at the tool frame's origin in the axes of
  ``wrench_frame``), with empty ``x, y, z, a, b, c`` for the lab to fill: a
  measurement file once filled (a half-filled one too: its empty rows are the
  poses not measured yet).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.files.float_text import format_float, format_floats
from optcal.files.units import rad_to_deg
from optcal.forked_calls import call_named, idle_cores
from optcal.planners.session.controller_interpolation import JointTrajectory
from optcal.planners.session.runnable_session import ELBOW_ASSUMPTION, RunnableSession
from optcal.planners.session.trajectory_yaml import joint_trajectory_yaml

if TYPE_CHECKING:
    from optcal.files.setup_file import Setup

__all__ = [
    "SessionLoads",
    "leg_trajectory_yaml",
    "measurements_template_csv",
    "pose_rows_csv",
    "session_csv",
    "session_files",
    "session_pose_list_csv",
    "session_summary",
]


@dataclass(frozen=True)
class SessionLoads:
    """The loaded measurements of a session, as the template lists them.

    Attributes:
        pose_index: (L,) the session pose (0-based, measuring order) each loaded row is measured at.
        wrench: (L, 6) the wrench to apply ``[fx, fy, fz, mx, my, mz]`` [N, N·m].
        frame: the axes of the wrench, ``"tool"`` or ``"world"`` (``[measurements] wrench_frame``).
    """

    pose_index: np.ndarray
    wrench: np.ndarray
    frame: str

    def per_pose(self, n_poses: int) -> np.ndarray:
        """(k,) loaded measurements at each pose."""
        return np.bincount(np.asarray(self.pose_index, int), minlength=n_poses)


def _measure_labels(session: RunnableSession) -> list[str]:
    labels = session.labels
    load = session.waypoint_load if session.waypoint_load is not None else np.zeros(session.t_s.size, int)
    out = []
    for m, lo in zip(session.waypoint_measure, load, strict=True):
        out.append("" if m == 0 else labels[m - 1] if lo == 0 else f"{labels[m - 1]}.{lo}")
    return out


def _csv_cells(texts: Sequence[str]) -> dict[str, str]:
    """Each distinct text as the cell :mod:`csv` writes of it (quoted where it holds a comma, a quote or a
    line break)."""
    cells = {}
    for text in set(texts):
        out = io.StringIO()
        csv.writer(out, lineterminator="\n").writerow([text, ""])
        cells[text] = out.getvalue()[:-2]  # less the empty last cell's "," and the line end
    return cells


def session_csv(session: RunnableSession) -> str:
    """The waypoint table (see the module docstring)."""
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerow(
        ["t_s", *session.limb_joint_names, *session.measurer_joint_names, "measure"]
    )
    t = format_floats(session.t_s)
    q = format_floats(rad_to_deg(session.waypoint_q_rad))
    a = format_floats(rad_to_deg(session.waypoint_q_measurer_rad))
    labels = _measure_labels(session)
    cell = _csv_cells(labels)
    # the numbers need no quoting: each row joined as csv.writer would write it
    out.writelines([",".join([t[i], *q[i], *a[i], cell[label]]) + "\n" for i, label in enumerate(labels)])
    return out.getvalue()


def leg_trajectory_yaml(session: RunnableSession) -> str:
    """The limb's path as a ROS 2 ``trajectory_msgs/JointTrajectory`` message in YAML
    (:func:`~optcal.planners.session.trajectory_yaml.joint_trajectory_yaml`).

    The waypoints of ``session.csv`` whose time is later than the previous one (the
    dwell at a pose shows as two points with the same positions, at rest), each with
    the time law's velocities and accelerations (zero at rest, at every dwell).
    """
    t, q = session.t_s, session.waypoint_q_rad
    ns = np.round(t * 1e9)
    idx = np.flatnonzero(np.concatenate([[True], np.diff(ns) > 0]))
    zero = np.zeros_like(q)
    qd = zero if session.waypoint_qd_rad_s is None else session.waypoint_qd_rad_s
    qdd = zero if session.waypoint_qdd_rad_s2 is None else session.waypoint_qdd_rad_s2
    traj = JointTrajectory(tuple(session.limb_joint_names), t[idx], q[idx], qd[idx], qdd[idx])
    return joint_trajectory_yaml(traj)


def measurements_template_csv(session: RunnableSession, loads: SessionLoads | None = None) -> str:
    """The rows to measure: label, both robots' planned joints [deg], the wrench with loads, empty ``x … c``."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    wrench_cols = ["fx", "fy", "fz", "mx", "my", "mz", "wrench_frame"] if loads is not None else []
    w.writerow(["pose", *session.limb_joint_names, *session.measurer_joint_names, *wrench_cols,
                "x", "y", "z", "a", "b", "c"])
    q, a = rad_to_deg(session.q_rad), rad_to_deg(session.q_measurer_rad)
    for i, label in enumerate(session.labels):
        rows = [(label, [""] * len(wrench_cols))]
        if loads is not None:
            mine = np.flatnonzero(np.asarray(loads.pose_index) == i)
            rows += [(f"{label}.{n + 1}", [*map(format_float, loads.wrench[r]), loads.frame])
                     for n, r in enumerate(mine)]
        for name, wrench in rows:
            w.writerow([name, *map(format_float, q[i]), *map(format_float, a[i]), *wrench, "", "", "", "", "", ""])
    return out.getvalue()


PoseRow = tuple[str, npt.ArrayLike, npt.ArrayLike, int]
"""``(label, q_rad (n,), q_measurer_rad (7,), measure)`` of one row of a pose list."""


def pose_rows_csv(
    limb_joint_names: Sequence[str],
    measurer_joint_names: Sequence[str],
    rows: Sequence[PoseRow],
    prismatic: npt.ArrayLike | None = None,
) -> str:
    """A pose list of ``rows`` = ``(label, q_rad (n,), q_measurer_rad (7,), measure)``: label, the limb's
    joints (deg; mm where ``prismatic``), the measurer's joints (deg), and ``measure`` when a row has 0."""
    n = len(limb_joint_names)
    slides = np.zeros(n, bool) if prismatic is None else np.asarray(prismatic, bool)
    with_measure = any(r[3] == 0 for r in rows)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["pose", *limb_joint_names, *measurer_joint_names, *(["measure"] if with_measure else [])])
    for label, q, a, measure in rows:
        cells = np.where(slides, 1e3 * np.asarray(q), rad_to_deg(np.asarray(q)))
        w.writerow([label, *map(format_float, cells), *map(format_float, rad_to_deg(np.asarray(a))),
                    *([str(measure)] if with_measure else [])])
    return out.getvalue()


def session_pose_list_csv(session: RunnableSession, setup: Setup | None = None, with_home: bool = True) -> str:
    """The session as a pose list ``plan --check`` passes (:func:`pose_rows_csv`; ``setup`` for its
    prismatic joints): ``home`` first (measure 0) when home is not the first pose and ``with_home``,
    then the poses in order with the via-poses (measure 0) where the moves pass them (those that
    are not poses of the session: the check passes those by itself)."""
    rows: list[PoseRow] = []
    if with_home and (session.n_poses == 0 or np.abs(session.home_rad - session.q_rad[0]).max() > 1e-12):
        rows.append(("home", session.home_rad, session.measurer_start_rad, 0))
    vias: dict[int, list[PoseRow]] = {}
    q_via, after, a_via = session.via_q_rad, session.via_after, session.via_q_measurer_rad
    for v in session.listed_vias():  # listed: the three arrays are there
        assert q_via is not None and after is not None and a_via is not None
        vias.setdefault(int(after[v]), []).append((f"via{v + 1}", q_via[v], a_via[v], 0))
    for m in range(session.n_poses + 1):
        rows += vias.get(m, [])
        if m < session.n_poses:
            rows.append((session.labels[m], session.q_rad[m], session.q_measurer_rad[m], 1))
    prismatic = None if setup is None else setup.chain.prismatic
    return pose_rows_csv(session.limb_joint_names, session.measurer_joint_names, rows, prismatic)


def session_files(session: RunnableSession, loads: SessionLoads | None = None) -> dict[str, str]:
    """File name -> text of every session file; the two long ones written at once where two cores are
    idle (:func:`optcal.forked_calls.call_named`, :func:`optcal.forked_calls.idle_cores`: the same texts)."""
    files = call_named({
        "session.csv": partial(session_csv, session),
        "leg_trajectory.yaml": partial(leg_trajectory_yaml, session),
    }, idle_cores())
    return {**files, "measurements_template.csv": measurements_template_csv(session, loads)}


def session_summary(session: RunnableSession) -> str:
    """A few lines for the terminal: time, least margins, the elbow, the start configuration, repairs."""
    start = ", ".join(
        f"{k} {v:.1f}" for k, v in zip(session.measurer_joint_names, rad_to_deg(session.measurer_start_rad), strict=True)
    )
    clear = [1e3 * c for c in session.move_min_clearance_m if np.isfinite(c)]
    n_meas = session.n_measurements
    loaded = f" ({n_meas - session.n_poses} of them loaded)" if n_meas > session.n_poses else ""
    speed_only = None if session.move_speed_only_s is None else float(session.move_speed_only_s.sum())
    lines = [
        f"session: {session.n_poses} poses, {n_meas} measurements{loaded}, {session.total_time_s / 60:.1f} min "
        f"({float(session.move_time_s.sum()):.0f} s moving at {100 * session.speed_fraction:.0f} % of the speed and "
        f"{100 * (session.acceleration_fraction or 0):.0f} % of the acceleration limits"
        + (f", {speed_only:.0f} s at the speeds alone" if speed_only is not None else "")
        + f"; {session.dwell_s:g} s per measurement), every move checked at "
        f"{float(rad_to_deg(session.resolution_rad)):g} deg",
        f"  least measurer margin {float(rad_to_deg(np.min(session.move_min_margin_rad))):.1f} deg"
        + (f", least clearance {min(clear):.0f} mm" if clear else "")
        + f", over an elbow band of +/- {float(rad_to_deg(session.elbow_band_rad)):g} deg"
        + (f" and {session.branch_margin.corners.n_corners} prior corners"
           if session.branch_margin is not None and session.branch_margin.corners.n_corners else ""),
        (f"  measurer start (set before bolting the flange to the foot): {start} deg" if session.end_rad is None
         else f"  the measurer stands at (resumed on its bolt-up, at the current estimate): {start} deg"),
        f"  elbow: {ELBOW_ASSUMPTION}",
    ]
    if session.pose_elbow_room_rad is not None and session.n_poses:
        room = rad_to_deg(session.pose_elbow_room_rad.min(axis=1))
        k = int(np.argmin(room))
        lines.append(f"  least elbow room at a pose: {room[k]:.0f} deg (pose {session.labels[k]})")
    if session.branch_margin is not None:
        lines.append(f"  {session.branch_margin.summary()}")
    if session.end_rad is not None:
        lines.append("  the session ends at the pose it began at (not where it starts)")
    n_via = int(session.move_n_via.sum())
    if n_via:
        lines.append(f"  {n_via} via-pose(s) on the way (no measurement there)")
    lines += [f"  {note}" for note in session.notes]
    if session.swaps:
        cost = "" if session.d_efficiency_selected is None or session.d_efficiency_session is None else (
            f": D-efficiency {100 * session.d_efficiency_selected:.2f} % -> {100 * session.d_efficiency_session:.2f} %")
        lines.append(f"  {len(session.swaps)} pose(s) swapped to chain the session{cost}")
    return "\n".join(lines)
