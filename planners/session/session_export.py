"""Files of a runnable session, for the lab and its robots.

- ``session.csv``: one row per waypoint (at the check resolution): ``t_s``, the
  limb's joints and the measurer's ``a1 … a7`` [deg], and ``measure`` (the
  pose id measured there, empty elsewhere). Measuring rows are followed, after
  the dwell, by the same joints at the next move's start.
- ``leg_trajectory.yaml``: the limb's path as a ROS 2
  ``trajectory_msgs/JointTrajectory`` in YAML (``joint_names``, ``points`` with
  ``positions`` [rad], ``velocities`` [rad/s, zero at poses] and
  ``time_from_start {sec, nanosec}``).
- ``measurements_template.csv``: pose id and planned joints, with empty
  ``x, y, z, a, b, c`` columns for the lab to fill (a measurement file once filled).
"""

from __future__ import annotations

import csv
import io

import numpy as np

from optcal.files.measurement_file import format_float
from optcal.files.units import rad_to_deg
from optcal.planners.session.runnable_session import RunnableSession

__all__ = [
    "leg_trajectory_yaml",
    "measurements_template_csv",
    "session_csv",
    "session_files",
    "session_summary",
]


def session_csv(session: RunnableSession) -> str:
    """The waypoint table (see the module docstring)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["t_s", *session.limb_joint_names, *session.measurer_joint_names, "measure"])
    q = rad_to_deg(session.waypoint_q_rad)
    a = rad_to_deg(session.waypoint_q_measurer_rad)
    for i in range(session.t_s.size):
        m = int(session.waypoint_measure[i])
        w.writerow(
            [
                format_float(session.t_s[i]),
                *map(format_float, q[i]),
                *map(format_float, a[i]),
                str(m) if m else "",
            ]
        )
    return out.getvalue()


def _time(t: float) -> tuple[int, int]:
    sec = int(np.floor(t))
    nsec = round((t - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return sec, nsec


def leg_trajectory_yaml(session: RunnableSession) -> str:
    """The limb's path as a ROS 2 ``trajectory_msgs/JointTrajectory`` message in YAML.

    One point per waypoint whose time is later than the previous one (the dwell
    at a pose shows as the gap between two points with the same positions).
    Velocities are the finite-difference speeds between waypoints, zero at the
    poses and at the ends.
    """
    t, q = session.t_s, session.waypoint_q_rad
    keep = np.concatenate([[True], np.diff(t) > 0])
    keep |= session.waypoint_measure > 0
    idx = np.flatnonzero(keep)
    qd = np.zeros((idx.size, q.shape[1]))
    dt = np.diff(t[idx])
    with np.errstate(invalid="ignore", divide="ignore"):
        fwd = np.diff(q[idx], axis=0) / dt[:, None]
    fwd = np.nan_to_num(fwd)
    qd[1:-1] = 0.5 * (fwd[:-1] + fwd[1:])
    stop = (session.waypoint_measure[idx] > 0) | np.concatenate([[True], dt == 0])
    qd[stop] = 0.0
    qd[-1] = 0.0
    lines = ["header:", "  frame_id: ''", "joint_names:"]
    lines += [f"  - {n}" for n in session.limb_joint_names]
    lines.append("points:")
    for k, i in enumerate(idx):
        sec, nsec = _time(float(t[i]))
        lines.append("  - positions: [" + ", ".join(format_float(v) for v in q[i]) + "]")
        lines.append("    velocities: [" + ", ".join(format_float(v) for v in qd[k]) + "]")
        lines.append(f"    time_from_start: {{sec: {sec}, nanosec: {nsec}}}")
    return "\n".join(lines) + "\n"


def measurements_template_csv(session: RunnableSession) -> str:
    """Pose id, the limb's and the measurer's planned joints [deg], empty ``x … c`` to fill."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(
        ["pose", *session.limb_joint_names, *session.measurer_joint_names, "x", "y", "z", "a", "b", "c"]
    )
    q, a = rad_to_deg(session.q_rad), rad_to_deg(session.q_measurer_rad)
    for i in range(session.n_poses):
        w.writerow([str(i + 1), *map(format_float, q[i]), *map(format_float, a[i]), "", "", "", "", "", ""])
    return out.getvalue()


def session_files(session: RunnableSession) -> dict[str, str]:
    """File name -> text of every session file."""
    return {
        "session.csv": session_csv(session),
        "leg_trajectory.yaml": leg_trajectory_yaml(session),
        "measurements_template.csv": measurements_template_csv(session),
    }


def session_summary(session: RunnableSession) -> str:
    """A few lines for the terminal: time, least margins, the start configuration, repairs."""
    j = session.to_json()
    start = ", ".join(f"{k} {v:.1f}" for k, v in j["measurer_start_deg"].items())
    clear = [c for c in (t["min_clearance_mm"] for t in j["transitions"]) if c is not None]
    lines = [
        f"session: {session.n_poses} poses, {j['total_time_s'] / 60:.1f} min "
        f"({j['move_time_s']:.0f} s moving at {100 * session.speed_fraction:.0f} % of the speed limits, "
        f"{session.dwell_s:g} s per measurement), every move checked at {j['resolution_deg']:g} deg",
        f"  least measurer margin {min(t['min_measurer_margin_deg'] for t in j['transitions']):.1f} deg"
        + (f", least clearance {min(clear):.0f} mm" if clear else ""),
        f"  measurer start (set before bolting the flange to the foot): {start} deg",
    ]
    n_via = int(session.move_n_via.sum())
    if n_via:
        lines.append(f"  {n_via} via-pose(s) on the way (no measurement there)")
    if session.swaps:
        lines.append(
            f"  {len(session.swaps)} pose(s) swapped to chain the session: D-efficiency "
            f"{100 * session.d_efficiency_selected:.2f} % -> {100 * session.d_efficiency_session:.2f} %"
        )
    return "\n".join(lines)
