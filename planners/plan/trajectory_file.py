"""A joint trajectory file (``leg_trajectory.yaml``) read for a limb: every way it can be wrong, one line.

:func:`~optcal.planners.session.controller_interpolation.parse_joint_trajectory_yaml`
reads the ``trajectory_msgs/JointTrajectory`` YAML; here, around it, what a
hand-edited or foreign file can hold besides: times that are not whole
numbers (``sec: abc``) or before the start, positions, velocities or accelerations that are not
finite (``.nan``), a joint named twice, and the limb's joints missing. Each is
a :class:`~optcal.errors.DataError` naming the file and the point; ``compensate
--trajectory`` and ``rehearse`` read the file through this.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from optcal.errors import DataError
from optcal.files.input_file import input_path, read_input_text

if TYPE_CHECKING:
    from optcal.planners.session.controller_interpolation import JointTrajectory

__all__ = ["read_joint_trajectory"]


def read_joint_trajectory(
    path: object, joint_names: Sequence[str], argument: str = "trajectory"
) -> tuple[JointTrajectory, list[int]]:
    """``(trajectory, columns)``: the file's :class:`JointTrajectory` and the column of each of the limb's
    ``joint_names`` in it (the file may name more joints, each once)."""
    from optcal.planners.session.controller_interpolation import parse_joint_trajectory_yaml

    p = input_path(path, argument, "a joint trajectory YAML (leg_trajectory.yaml)")
    text = read_input_text(p, "trajectory file", DataError)
    try:
        traj = parse_joint_trajectory_yaml(text)
    except DataError as err:
        raise DataError(f"{p}: {err}") from None
    except (ValueError, TypeError, AttributeError) as err:  # a time or value that is no number
        raise DataError(
            f"{p}: not a joint trajectory optcal reads ({' '.join(str(err).split())}): time_from_start needs whole "
            "numbers sec and nanosec, positions numbers"
        ) from None
    _check_values(traj, Path(p))
    names = list(traj.joint_names)
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise DataError(f"{p}: joint_names names {', '.join(twice)} twice; name each joint once")
    missing = [n for n in joint_names if n not in names]
    if missing:
        raise DataError(f"{p}: the trajectory has no joint {missing[0]}; its joints: {', '.join(names)}")
    return traj, [names.index(n) for n in joint_names]


def _check_values(traj: JointTrajectory, path: Path) -> None:
    if traj.t_s.size and traj.t_s[0] < 0:  # time_from_start counts from the trajectory's start
        raise DataError(
            f"{path}: point 1 of the joint trajectory is at {traj.t_s[0]:g} s, before the start; "
            "time_from_start must be >= 0"
        )
    for what, values in (("positions", traj.positions), ("velocities", traj.velocities), ("accelerations", traj.accelerations)):
        if values is None:
            continue
        bad = np.argwhere(~np.isfinite(values))
        if bad.size:
            k, j = bad[0]
            raise DataError(
                f"{path}: point {k + 1} of the joint trajectory has {what} {float(values[k, j])!r} for joint "
                f"{traj.joint_names[j]}; every value must be a finite number"
            )
