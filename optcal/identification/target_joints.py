"""Joint values that put a problem's model on target tool poses: damped Gauss-Newton within the limits.

The targets are the problem's ``T_world_tool_measured`` (N, 4, 4); the model is
the problem's at parameters ``x`` (offsets, geometry, frames and, with
compliance, the deflection of the loads at each new configuration). Per target,
from a start ``q0``, with damped minimum-norm steps (a redundant limb's joints
move least) clipped to the joint limits::

    e(q) = [p(q) - p*;  Log(R*ᵀ R(q))]            (orientation rows dropped for position-only targets)
    dq = -Jᵀ (J Jᵀ + λ² I)⁻¹ e,   q <- clip(q + dq, lower, upper)

``J`` is the problem's offset columns (``t = q + dq``: d/d(offset) is d/dq,
unweighted back to m and rad); ``tau`` is re-evaluated at each new ``q`` (its
change with ``q`` is left out of ``J``: the fixed point is the same). A step
that does not lower the error is retried shorter (λ up) and a target whose
steps stop helping (λ at :data:`_STALLED`) is left where it is: nothing is
checked here, callers read the errors at the result.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.identification.identification_problem import IdentificationProblem

__all__ = ["target_joints"]

_DONE = 1e-12  # errors [m, rad] at which a target stops iterating
_MAX_ITERATIONS = 60
_LAMBDA = 1e-6  # damping of the steps [m or rad]: negligible against any reachable step
_STALLED = 1e4  # damping at which a target's steps no longer move it (unreachable, or held at a limit)


def _errors(
    problem: IdentificationProblem, x: np.ndarray, position_only: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Errors (N, 6 or 3) [m, rad] and their Jacobian (N, 6 or 3, n_joints) over the encoder values."""
    e_pos, e_ori = problem.pose_errors(x)
    J = problem.pose_jacobians(x)
    reg = problem.parameters
    cols = [reg.index(f"offset.{j}") for j in problem.chain.joint_names]
    sigma = np.array([problem.noise.sigma_position_m] * 3 + [problem.noise.sigma_orientation_rad] * 3)
    J = J[:, :, cols] * sigma[: J.shape[1], None]  # back to m and rad
    if position_only:
        return e_pos, J[:, :3]
    return np.concatenate([e_pos, e_ori], axis=1), J


def target_joints(
    problem: IdentificationProblem, x: np.ndarray, q0_rad: npt.ArrayLike, position_only: bool = False
) -> tuple[np.ndarray, int]:
    """``(q (N, n_joints), steps)``: joint values [rad; m] reaching ``problem``'s targets from ``q0_rad``
    (see the module docstring); the errors left are ``problem.replace(q_rad=q).pose_errors(x)``."""
    if problem.T_world_tool_measured is None:
        raise ArgumentError("problem", "needs the targets as T_world_tool_measured")
    chain = problem.chain
    q = np.clip(np.array(q0_rad, dtype=float), chain.lower_rad, chain.upper_rad)
    if q.shape != (problem.n_poses, chain.n_joints):
        raise ArgumentError("q0_rad", f"must have shape ({problem.n_poses}, {chain.n_joints}), got {q.shape}")
    lam = np.full(q.shape[0], _LAMBDA)
    e, J = _errors(problem.replace(q_rad=q), x, position_only)
    cost = np.einsum("ni,ni->n", e, e)
    steps = 0
    while steps < _MAX_ITERATIONS:
        live = np.flatnonzero((np.abs(e).max(axis=1) > _DONE) & (lam < _STALLED))
        if not live.size:
            break
        steps += 1
        Jl = J[live]
        A = Jl @ np.swapaxes(Jl, 1, 2) + (lam[live] ** 2)[:, None, None] * np.eye(Jl.shape[1])
        dq = -np.einsum("nji,nj->ni", Jl, np.linalg.solve(A, e[live][..., None])[..., 0])
        trial = np.clip(q[live] + dq, chain.lower_rad, chain.upper_rad)
        e_new, J_new = _errors(problem.subset(live).replace(q_rad=trial), x, position_only)
        new_cost = np.einsum("ni,ni->n", e_new, e_new)
        ok = new_cost < cost[live]
        rows = live[ok]
        q[rows], e[rows], J[rows], cost[rows] = trial[ok], e_new[ok], J_new[ok], new_cost[ok]
        lam[live[~ok]] *= 100.0  # a step that did not help: shorter, along the gradient
        lam[rows] = np.maximum(lam[rows] / 10.0, _LAMBDA)
    return q, steps
