"""A joint trajectory as ROS 2 ``trajectory_msgs/JointTrajectory`` YAML text: one writer for the files optcal writes.

``leg_trajectory.yaml`` (``plan``) and ``compensated_trajectory.yaml`` (``compensate --trajectory``) share
it: block style, one line per vector, each number the shortest text that reads back to the same float in
YAML 1.1 (:func:`~optcal.files.float_text.yaml_floats`), ``time_from_start`` as whole seconds and
nanoseconds. :func:`~optcal.planners.session.controller_interpolation.parse_joint_trajectory_yaml` reads it
(a file in exactly this layout by regular expressions, :func:`~.controller_interpolation.written_trajectory`).
"""

from __future__ import annotations

import json
import re

import numpy as np

from optcal.files.float_text import yaml_floats
from optcal.planners.session.controller_interpolation import PLAIN_NAME, YAML_WORDS, JointTrajectory

__all__ = ["joint_trajectory_yaml", "time_from_start"]

_PLAIN_NAME = re.compile(rf"{PLAIN_NAME}\Z")


def time_from_start(t_s: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a time [s], the nanoseconds rounded (a carry into the seconds where they round up)."""
    sec = int(np.floor(t_s))
    nsec = round((t_s - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return sec, nsec


def _name(name: str) -> str:
    """A joint name as YAML reads it back as that string: plain, or double-quoted (JSON's quoting is YAML's)."""
    return name if _PLAIN_NAME.match(name) and name.lower() not in YAML_WORDS else json.dumps(name)


def joint_trajectory_yaml(traj: JointTrajectory) -> str:
    """``traj`` as a ``trajectory_msgs/JointTrajectory`` message in YAML: each point's positions, its velocities
    and accelerations where the trajectory carries them, and its ``time_from_start``."""
    lines = ["header:", "  frame_id: ''", "joint_names:", *(f"  - {_name(n)}" for n in traj.joint_names), "points:"]
    fields = [(key, yaml_floats(a)) for key, a in (("positions", traj.positions), ("velocities", traj.velocities),
                                                    ("accelerations", traj.accelerations)) if a is not None]
    for k, t in enumerate(traj.t_s.tolist()):
        for j, (key, rows) in enumerate(fields):
            lines.append(("  - " if j == 0 else "    ") + f"{key}: [" + ", ".join(rows[k]) + "]")
        sec, nsec = time_from_start(t)
        lines.append(f"    time_from_start: {{sec: {sec}, nanosec: {nsec}}}")
    return "\n".join(lines) + "\n"

