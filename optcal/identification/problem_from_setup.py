"""The identification problem of a setup and a pose set: its markers, sessions and loads.

:func:`build_problem` reads what the pose set carries (marker columns, a ``session``
column, wrench columns) and what the setup adds (nominal frames, noise, priors, marker
positions, gravity) into one :class:`~optcal.identification.identification_problem.IdentificationProblem`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from optcal.errors import SetupError
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.parameters import with_markers
from optcal.identification.sessions import pose_sessions, session_registry
from optcal.statics.gravity_torque import link_masses

if TYPE_CHECKING:
    from optcal.files.pose_set import PoseSet
    from optcal.files.setup_file import Setup

__all__ = ["build_problem"]


def build_problem(setup: Setup, poses: PoseSet, backend: str = "numpy") -> IdentificationProblem:
    """Build the identification problem of a :class:`~optcal.files.setup_file.Setup` and a pose set.

    ``poses`` is a :class:`~optcal.files.measurement_file.PoseSet` (with or without
    measurements). Orientation rows are used when the poses carry measured
    orientations, or for a plan when the setup's noise model has them.
    """
    if setup.base.T_nominal is None or setup.tool.T_nominal is None:
        missing = "[base]" if setup.base.T_nominal is None else "[tool]"
        raise SetupError(f"{setup.path}: {missing} nominal frame is required (xyz_m, rpy_rad)")
    use_orientation = poses.has_orientation if poses.T_world_tool is not None else True
    registry = setup.parameters
    markers = tuple(getattr(poses, "marker_labels", ()) or ())
    given = getattr(setup, "marker_xyz_m", {}) or {}
    marker_xyz0 = np.array([given.get(k, np.zeros(3)) for k in markers]).reshape(len(markers), 3)
    if markers and not registry.group_indices("marker").size:
        registry = with_markers(registry, markers)
        std = getattr(setup, "marker_prior_std_m", None)
        if std is not None:
            registry = registry.with_priors(
                {f"marker.{k}.{c}": std for k in markers if k in given for c in "xyz"}
            )
    names, index = pose_sessions(poses)
    if names:
        registry = session_registry(registry, names, getattr(setup, "tool_per_session", False))
    return IdentificationProblem(
        setup.chain,
        registry,
        poses.q_rad,
        setup.base.T_nominal,
        setup.tool.T_nominal,
        setup.noise,
        poses.T_world_tool,
        use_orientation=use_orientation,
        backend=backend,
        pose_labels=poses.labels,
        marker_labels=markers,
        marker_xyz0=marker_xyz0,
        p_markers_measured=getattr(poses, "p_markers_m", None),
        session_names=names,
        session_index=index,
        wrench=getattr(poses, "wrench", None),
        wrench_frame=setup.measurements.wrench_frame,
        link_masses=link_masses(setup.chain) if getattr(setup, "gravity", False) else None,
    )

