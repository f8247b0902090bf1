"""Compensated joint commands: the encoder values that bring the calibrated limb to target tool poses.

A target is a tool pose ``T*`` in the measurer's base frame: given, or where
the nominal model puts the tool at commanded joints ``q_c`` (the nominal robot
in the calibrated frames, rigid): ``T* = T_world_base · FK_nominal(q_c) · T_foot_tool``.
The calibrated model at encoder commands ``q`` predicts
``T(q) = T_world_base · FK_calibrated(q + dq + C·tau(q)) · T_foot_tool``
(:class:`~optcal.identification.identification_problem.IdentificationProblem`
on the calibrated registry: offsets, geometry and, with compliance, the
deflection of the loads and the limb's own weight at ``q``). Per target,
damped Gauss-Newton from ``q_c`` within the joint limits
(:func:`~optcal.identification.target_joints.target_joints`). A target not
reached within ``tolerance`` inside the limits is refused, named, with the
joint at its limit.

The predicted error of each compensated pose is the calibration's covariance
propagated to it: ``J_x C J_xᵀ`` with ``J_x`` the pose's Jacobian over every
parameter (frames included) at the compensated joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import DataError
from optcal.files.units import m_to_mm, rad_to_deg
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.target_joints import target_joints

__all__ = ["CompensationResult", "compensate_targets", "predicted_pose_std"]

TOLERANCE_M_RAD = 1e-6  # a target is reached when its position [m] and rotation [rad] errors are below this


@dataclass(frozen=True)
class CompensationResult:
    """Compensated commands for N targets of an n-joint limb.

    Attributes:
        labels: (N,) the targets' names.
        q_commanded_rad: (N, n) the start (the commanded joints, or the given start) [rad; m].
        q_rad: (N, n) the compensated encoder commands [rad; m].
        position_error_mm: (N,) residual ``|p(q) - p*|`` at ``q_rad``.
        orientation_error_deg: (N,) residual angle of ``R*ᵀ R(q)`` (None: position-only targets).
        predicted_std_mm: (N, 3) predicted 1-sigma of the compensated tool position per world axis.
        predicted_std_deg: (N, 3) the same of its orientation (rotation vector components).
        deflection_rad: (N, n) the joints' load and gravity deflection ``C·tau`` at ``q_rad``
            (zeros for a rigid model).
        iterations: Gauss-Newton steps taken.
        T_target: (N, 4, 4) the targets in the measurer's base [m].
    """

    labels: tuple[str, ...]
    q_commanded_rad: np.ndarray
    q_rad: np.ndarray
    position_error_mm: np.ndarray
    orientation_error_deg: np.ndarray | None
    predicted_std_mm: np.ndarray
    predicted_std_deg: np.ndarray
    deflection_rad: np.ndarray
    iterations: int
    T_target: np.ndarray

    @property
    def correction_rad(self) -> np.ndarray:
        """(N, n) ``q - q_commanded``."""
        return self.q_rad - self.q_commanded_rad


def predicted_pose_std(
    problem: IdentificationProblem, x: np.ndarray, covariance: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted 1-sigma (N, 3) [m] and (N, 3) [rad] of the model's tool position and orientation
    at ``problem``'s poses, from the parameters' ``covariance`` (n, n) [SI]."""
    p = problem.replace(use_orientation=True)
    J = p.pose_jacobians(x)
    sigma = np.array([p.noise.sigma_position_m] * 3 + [p.noise.sigma_orientation_rad] * 3)
    J = J * sigma[None, :, None]
    var = np.einsum("nip,pq,niq->ni", J, np.nan_to_num(covariance), J)
    std = np.sqrt(np.clip(var, 0.0, None))
    return std[:, :3], std[:, 3:]


def _refusal(
    problem: IdentificationProblem, x: np.ndarray, q_start: np.ndarray, q: np.ndarray, missed: np.ndarray,
    pos: np.ndarray, ori: np.ndarray,
) -> str:
    """The refusal of the first missed target: what is left, each joint held at its limit with how far inside
    that limit the target was commanded and the correction the calibration asks of it there (first order:
    ``q_c - t(q_c)``, ``t`` the calibrated joint angles at the command), and the fix."""
    chain = problem.chain
    i = int(missed[0])
    held = []
    for k in range(chain.n_joints):
        lo, hi = abs(q[i, k] - chain.lower_rad[k]), abs(q[i, k] - chain.upper_rad[k])
        if min(lo, hi) < 1e-9:
            held.append((k, chain.lower_rad[k] if lo <= hi else chain.upper_rad[k], "lower" if lo <= hi else "upper"))
    text = (
        f"target {problem.pose_labels[i]} is not reached within the joint limits (left {m_to_mm(pos[i]):.3g} mm, "
        f"{rad_to_deg(ori[i]):.3g} deg"
    )
    if not held:
        return text + f"; {missed.size} target(s) in all): move it inside the workspace"
    t_c = problem.subset([i]).replace(q_rad=q_start[[i]]).joint_angles(x)[0]
    parts, needed = [], 0.0
    for k, limit, side in held:
        room, asked = rad_to_deg(abs(limit - q_start[i, k])), rad_to_deg(q_start[i, k] - t_c[k])
        needed = max(needed, float(abs(asked)))
        parts.append(
            f"{chain.joint_names[k]} commanded {room:.3g} deg inside its {side} limit, the calibration asks "
            f"{asked:+.3g} deg of it there"
        )
    names = ", ".join(chain.joint_names[k] for k, _, _ in held)
    return (
        text + f"; joint(s) {names} at their limits: {'; '.join(parts)}; {missed.size} target(s) in all): "
        f"keep the targets more than the calibration's correction (here {needed:.3g} deg) inside the joint "
        "limits; a calibration session's poses sit at the limits by design: compensate the poses the robot "
        "works at (e.g. an ISO 9283 plan, `optcal plan --iso9283`)"
    )


def compensate_targets(
    problem: IdentificationProblem,
    x: np.ndarray,
    q_start_rad: npt.ArrayLike,
    covariance: np.ndarray | None = None,
    position_only: bool = False,
    tolerance: float = TOLERANCE_M_RAD,
) -> CompensationResult:
    """Compensated commands (see the module docstring).

    Args:
        problem: the calibrated model on the targets: ``T_world_tool_measured`` (N, 4, 4) the targets,
            its wrench the loads at each target, its registry the calibration's (one offset per joint).
        x: (n,) the calibrated parameters on ``problem``'s registry [SI].
        q_start_rad: (N, n_joints) where each target's search starts (the commanded joints).
        covariance: (n, n) the parameters' covariance [SI] for the predicted errors (None: zeros).
        position_only: targets without orientation (the limb's extra freedom kept nearest the start).
        tolerance: the largest position [m] and rotation [rad] error of a reached target.
    """
    q, steps = target_joints(problem, x, q_start_rad, position_only)
    final = problem.replace(q_rad=q)
    e_pos, e_ori = final.pose_errors(x)
    pos, ori = np.linalg.norm(e_pos, axis=1), np.linalg.norm(e_ori, axis=1)
    missed = np.flatnonzero((pos > tolerance) | ((ori > tolerance) & (not position_only)))
    if missed.size:
        raise DataError(_refusal(problem, x, np.asarray(q_start_rad, dtype=float), q, missed, pos, ori))
    n = problem.n_parameters
    std_p, std_o = predicted_pose_std(final, x, np.zeros((n, n)) if covariance is None else covariance)
    return CompensationResult(
        problem.pose_labels,
        np.array(q_start_rad, dtype=float),
        q,
        m_to_mm(pos),
        None if position_only else rad_to_deg(ori),
        m_to_mm(std_p),
        rad_to_deg(std_o),
        final.deflection_rad(x),
        steps,
        problem.measured_tool_poses,
    )
