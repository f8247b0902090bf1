"""A job's ``setup`` and ``data`` arguments read as the jobs read them: a file or the object itself.

A setup argument is a setup file (TOML) or a :class:`~optcal.files.setup_file.Setup`; a data
argument a pose list or measurement file (CSV), a :class:`~optcal.files.pose_set.PoseSet`, or a
job's result that holds poses (:class:`~optcal.app.simulate_job.Simulation`,
:class:`~optcal.app.plan_job.Plan`, :class:`~optcal.app.extract_job.Extract`).
"""

from __future__ import annotations

import os
import sys

from optcal.app.measured_input import read_measured
from optcal.app.setup_loading import load_setup
from optcal.errors import ArgumentError, DataError
from optcal.files.dataset_file import read_dataset
from optcal.files.measurement_file import read_poses
from optcal.files.pose_set import PoseSet, duplicate_rows
from optcal.files.setup_file import Setup

__all__ = ["as_poses", "as_setup", "poses_and_skipped", "refuse_copies"]

# the jobs' results that hold poses: (module, class, the attribute holding them). A result exists
# only once its module is loaded, so they are looked up in sys.modules: reading a data argument
# loads no job (and no job's module imports another's to read its inputs)
_POSE_RESULTS = (
    ("optcal.app.extract_job", "Extract", "measurements"),
    ("optcal.app.simulate_job", "Simulation", "measurements"),
    ("optcal.app.plan_job", "Plan", "poses"),
)


def as_setup(setup) -> Setup:
    """A job's ``setup`` argument (a file or a :class:`Setup`) as a :class:`Setup`."""
    return setup if isinstance(setup, Setup) else load_setup(setup)


def refuse_copies(poses: PoseSet, allow_duplicates: bool) -> None:
    """A DataError naming identical measured rows (copies, not measurements) unless ``allow_duplicates``:
    they would shrink every std."""
    if allow_duplicates or poses.T_world_tool is None:
        return
    pairs = duplicate_rows(poses)
    if pairs:
        shown = ", ".join(f"{a} and {b}" for a, b in pairs[:3]) + (f" (and {len(pairs) - 3} more)" if len(pairs) > 3 else "")
        raise DataError(
            f"{poses.source}: poses {shown} are identical rows (joints and measurement): copies, not new "
            "measurements, would shrink every std; remove the copies, or pass --allow-duplicates if they are real"
        )


def poses_and_skipped(data, setup: Setup, require_measurements: bool = False) -> tuple[PoseSet, tuple[str, ...]]:
    """The poses of ``data`` and the labels of its rows not measured yet (files only).

    A file is read by the streaming reader first (a complete file of any size, a few MB at a
    time); a file it refuses is read again row by row, leaving out the rows not measured yet (a
    half-filled template) and via-poses: that reader names the error where the file still fails.
    """
    if not isinstance(data, str | os.PathLike):  # poses already read (or a wrong type, named by as_poses)
        return as_poses(data, setup, require_measurements), ()
    try:
        return as_poses(data, setup, require_measurements), ()
    except DataError:
        return read_measured(data, setup, require_measurements)


def _held_poses(data):
    """``data``'s poses when it is a job's result that holds some, else ``data``."""
    for module_name, class_name, attribute in _POSE_RESULTS:
        module = sys.modules.get(module_name)
        if module is not None and isinstance(data, getattr(module, class_name)):
            return getattr(data, attribute)
    return data


def as_poses(data, setup: Setup, require_measurements: bool = False, argument: str = "data") -> PoseSet:
    """A job's ``data`` argument (a file, :class:`PoseSet`, :class:`Simulation` or :class:`Plan`) as a
    :class:`PoseSet` of the setup's limb (a measurement file read with the setup's ``[measurements]``)."""
    data = _held_poses(data)
    if isinstance(data, PoseSet):
        poses = data
    elif require_measurements:  # a measurement file, read with the setup's [measurements]
        return read_poses(
            data, setup.chain.joint_names, True, fmt=setup.measurements, prismatic=setup.chain.prismatic,
            argument=argument,
        )
    else:  # a measurement file in the setup's [measurements] format, or optcal's pose list
        return read_dataset(data, setup.chain.joint_names, setup.measurements, setup.chain.prismatic, argument)
    if tuple(poses.joint_names) != tuple(setup.chain.joint_names):
        raise ArgumentError(
            "data", f"has joints {', '.join(poses.joint_names)}, the setup's limb {', '.join(setup.chain.joint_names)}"
        )
    if require_measurements and poses.T_world_tool is None:
        raise DataError(f"{poses.source}: calibration needs measured poses (columns x, y, z, and a, b, c)")
    return poses
