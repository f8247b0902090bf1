"""The identification Jacobian: each pose's noise-weighted residual rows on every parameter.

For pose i the tool frame moves by a local twist ``xi = [v; w]`` (tool axes) per unit of
each parameter: an offset or a compliance turns its joint (the compliance by the joint's
torque), a geometry error moves its joint's placement, a base or tool error its frame
(``rho`` along ``Exp(phi)^T``, ``phi`` through ``Jr(phi)``), each session's frames acting
on that session's poses only. A marker k at ``m_k`` in the tool frame moves by
``v + w x m_k`` plus its own error. Position rows are those twists in the world frame over
``sigma_position``; orientation rows ``Jr^-1(e) w / sigma_orientation`` at the pose's
orientation error ``e`` (DOMAIN.md, the residuals of
:mod:`optcal.identification.identification_problem`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.kinematics.forward_kinematics import fk_jacobian, joint_frames
from optcal.kinematics.rigid_motion import (
    adjoint_inverse,
    exp_so3,
    inverse_transform,
    log_so3,
    right_jacobian_inv_so3,
    right_jacobian_so3,
    skew,
)

if TYPE_CHECKING:  # the type only: the problem's methods call this module
    from optcal.identification.identification_problem import IdentificationProblem
    from optcal.kinematics.chain import Chain

__all__ = ["pose_jacobians"]


def _geometry_twists(
    problem: IdentificationProblem,
    x: np.ndarray,
    chain: Chain,
    t: np.ndarray,
    T_bf: np.ndarray,
    T_ft: np.ndarray,
    xi: np.ndarray,
) -> None:
    """Fill ``xi``'s geometry columns: a placement error of joint k is a twist in joint k's
    frame (after ``M_k E_k``), carried to the tool."""
    cols = problem.columns
    F = joint_frames(chain, t)
    Ad_tool_from_tip = adjoint_inverse(T_ft)
    errors = cols.joint_errors(x)
    to_tool = {  # joint k frame -> tool, (N, 6, 6), once per joint
        k: np.swapaxes(adjoint_inverse(inverse_transform(F[:, k]) @ T_bf), 1, 2) @ Ad_tool_from_tip.T
        for k in errors
    }
    for i, k, twist in zip(cols.geometry, cols.geometry_joints, cols.geometry_twists, strict=True):
        phi = errors[int(k)][1]
        local = np.concatenate([exp_so3(phi).T @ twist[:3], right_jacobian_so3(phi) @ twist[3:]])
        xi[:, :, i] = local @ to_tool[int(k)]


def _columns(idx: np.ndarray) -> np.ndarray | slice:
    """``idx`` as a slice when it is a run of consecutive columns (a strided write, not a scatter)."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _frame_twists(problem: IdentificationProblem, x: np.ndarray, T_bt: np.ndarray, xi: np.ndarray) -> None:
    """Fill ``xi``'s base and tool columns, each session's on that session's poses only."""
    cols = problem.columns
    for s, idx in enumerate(cols.tool):
        phi_t = x[idx[3:]]
        if len(cols.tool) == 1:
            xi[:, :3, _columns(idx[:3])] = exp_so3(phi_t).T
            xi[:, 3:, _columns(idx[3:])] = right_jacobian_so3(phi_t)
        else:
            rows = np.flatnonzero(problem.tool_session_index == s)
            xi[np.ix_(rows, np.arange(3), idx[:3])] = exp_so3(phi_t).T
            xi[np.ix_(rows, np.arange(3, 6), idx[3:])] = right_jacobian_so3(phi_t)
    Ad_bt = adjoint_inverse(T_bt)
    for s, idx in enumerate(cols.base):
        phi_b = x[idx[3:]]
        xi_base = np.zeros((6, 6))
        xi_base[:3, :3] = exp_so3(phi_b).T
        xi_base[3:, 3:] = right_jacobian_so3(phi_b)
        if len(cols.base) == 1:
            xi[:, :, _columns(idx)] = Ad_bt @ xi_base
        else:
            rows = np.flatnonzero(problem.session_index == s)
            xi[np.ix_(rows, np.arange(6), idx)] = Ad_bt[rows] @ xi_base


def _tool_twists(
    problem: IdentificationProblem, x: np.ndarray, model: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(xi (N, 6, n), T_world_tool (N, 4, 4), the model poses (N, 4, 4))``: the local twists of the
    tool frame ``[v; w]`` per unit of each parameter and the tool poses at ``x`` they are taken at;
    with ``model``, those poses as :meth:`~optcal.identification.identification_problem.IdentificationProblem.predict`
    computes them (its products in its order, so the same numbers; the Jacobian's own are grouped otherwise),
    else the Jacobian's poses again."""
    cols = problem.columns
    N, n = problem.n_poses, problem.n_parameters
    T_wb, T_ft = problem.pose_frames(x)
    t = problem.joint_angles(x)
    chain = problem.chain_at(x)
    T_bf, J_tip = fk_jacobian(chain, t, problem.backend)
    T_bt = T_bf @ T_ft  # base (corrected) -> tool
    xi = np.zeros((N, 6, n))
    xi[:, :, _columns(cols.offset)] = adjoint_inverse(T_ft) @ J_tip[:, :, _columns(cols.offset_joints)]
    if cols.compliance.size:  # d t_k / d c_k = tau_k: joint k's column times its torque
        tau = problem.tau_Nm[:, cols.compliance_joints]
        xi[:, :, cols.compliance] = (adjoint_inverse(T_ft) @ J_tip[:, :, cols.compliance_joints]) * tau[:, None, :]
    if cols.geometry.size:
        _geometry_twists(problem, x, chain, t, T_bf, T_ft, xi)
    _frame_twists(problem, x, T_bt, xi)
    T = T_wb @ T_bt
    if not model:
        return xi, T, T
    return xi, T, T_wb @ T_bf @ T_ft if _fk_is_tip_pose(chain, problem.backend) else problem.predict(x)


def _fk_is_tip_pose(chain: Chain, backend: str) -> bool:
    """Whether ``fk`` of this backend returns ``fk_jacobian``'s tip poses (one code computes both)."""
    return backend in ("numpy", "pinocchio") or (backend == "torch" and bool(chain.prismatic.any()))


def pose_jacobians(problem: IdentificationProblem, x: npt.ArrayLike) -> np.ndarray:
    """Per-pose blocks of the weighted data Jacobian (N, rows_per_pose, n) [1/SI] at parameters ``x``,
    rows as :meth:`~optcal.identification.identification_problem.IdentificationProblem.data_residual`."""
    return _jacobians(problem, np.asarray(x, dtype=float), False)[0]


def pose_jacobians_and_model(problem: IdentificationProblem, x: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``(pose_jacobians(problem, x), the model tool poses (N, 4, 4))``: the poses as
    :meth:`~optcal.identification.identification_problem.IdentificationProblem.predict` gives them
    (the same numbers), from the kinematics the Jacobian evaluates anyway."""
    return _jacobians(problem, np.asarray(x, dtype=float), True)


def _jacobians(problem: IdentificationProblem, x: np.ndarray, model: bool) -> tuple[np.ndarray, np.ndarray]:
    N, n = problem.n_poses, problem.n_parameters
    xi, T, T_model = _tool_twists(problem, x, model)
    sigma_p = problem.noise.sigma_position_m
    if problem.n_markers:
        # marker k at m_k in the tool frame moves by v + w x m_k per tool twist [v; w]
        m = problem.marker_xyz(x)
        local = xi[:, None, :3, :] - np.einsum("kij,njp->nkip", skew(m), xi[:, 3:, :])
        local[:, np.arange(problem.n_markers)[:, None], np.arange(3)[None, :], problem.columns.markers] += 1.0
        J_pos = np.einsum("nij,nkjp->nkip", T[:, :3, :3], local)
        J_pos *= problem.marker_seen[:, :, None, None]
        J_pos = J_pos.reshape(N, 3 * problem.n_markers, n) / sigma_p
    else:
        J = np.empty((N, problem.rows_per_pose, n))  # the position rows, then the orientation rows, in place
        J_pos = J[:, :3]
        np.matmul(T[:, :3, :3], xi[:, :3, :], out=J_pos)
        J_pos /= sigma_p
    if not problem.use_orientation:
        return J_pos if problem.n_markers else J, T_model
    T_meas = problem.measured_poses(T)
    e_ori = log_so3(np.swapaxes(T_meas[:, :3, :3], 1, 2) @ T[:, :3, :3])
    sigma_o = problem.noise.sigma_orientation_rad
    if problem.n_markers:
        return np.concatenate([J_pos, right_jacobian_inv_so3(e_ori) @ xi[:, 3:, :] / sigma_o], axis=1), T_model
    np.matmul(right_jacobian_inv_so3(e_ori), xi[:, 3:, :], out=J[:, 3:])
    J[:, 3:] /= sigma_o
    return J, T_model
