"""Each pose's errors, model against measurement, and the noise-weighted rows they make.

The residuals of :mod:`optcal.identification.identification_problem`: position
``p_model - p_measured`` [m] in the world frame (with K markers one block per marker, zero
where a marker is missing) and orientation ``Log(R_measured^T R_model)`` [rad]; weighted by
the noise model, stacked pose-major ``[p_0, o_0, p_1, o_1, …]``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from optcal.kinematics.rigid_motion import log_so3

if TYPE_CHECKING:  # the type only: the problem's methods call this module
    from optcal.identification.identification_problem import IdentificationProblem

__all__ = ["model_errors", "stack_rows", "weighted_rows"]


def model_errors(problem: IdentificationProblem, T: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(position (N, 3) or (N, 3K) [m], orientation (N, 3) [rad])`` errors of the model tool
    poses ``T`` (N, 4, 4) at parameters ``x`` against the problem's measurements (zero for a plan)."""
    T_meas = problem.measured_poses(T)
    if problem.n_markers:
        p = T[:, None, :3, 3] + np.einsum("nij,kj->nki", T[:, :3, :3], problem.marker_xyz(x))
        meas = p if problem.p_markers_measured is None else problem.p_markers_measured
        e_pos = np.where(problem.marker_seen[:, :, None], p - np.nan_to_num(meas), 0.0)
        e_pos = e_pos.reshape(T.shape[0], -1)
    else:
        e_pos = T[:, :3, 3] - T_meas[:, :3, 3]
    e_ori = log_so3(np.swapaxes(T_meas[:, :3, :3], 1, 2) @ T[:, :3, :3])
    return e_pos, e_ori


def stack_rows(use_orientation: bool, r_pos: np.ndarray, r_ori: np.ndarray) -> np.ndarray:
    """Pose-major stacking of (N, 3, …) position and orientation blocks (orientation left out
    for position-only data)."""
    if not use_orientation:
        return r_pos.reshape((-1,) + r_pos.shape[2:])
    return np.concatenate([r_pos, r_ori], axis=1).reshape((-1,) + r_pos.shape[2:])


def weighted_rows(problem: IdentificationProblem, e_pos: np.ndarray, e_ori: np.ndarray) -> np.ndarray:
    """The weighted data residuals (N * rows_per_pose,) [1] of the errors ``(e_pos, e_ori)``."""
    noise = problem.noise
    return stack_rows(problem.use_orientation, e_pos / noise.sigma_position_m, e_ori / noise.sigma_orientation_rad)
