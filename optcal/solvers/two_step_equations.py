"""The two-step fixed point as estimating equations, its covariance, and a batch solver.

A round of the paper's alternation (:mod:`.two_step`) leaves ``x`` unchanged
exactly when its increments are zero, i.e. when ``psi(x, y) = 0`` with
(positions ``dp_i = p_d,i - p_r,i`` in the base frame, ``R_d,i`` the
measured rotations in the base frame, ``R_r,i`` the model's):

- Step 1, positions (eq. 9-12): ``sum_i A_i^T dp_i = 0``, ``A_i = [I | [p_r,i x]^T | R_r,i]`` (9 rows);
- Step 1, tool rotation (eq. 13): the projected mean of ``R_r,i^T R_d,i`` is
  ``I``, i.e. its skew part ``vee(M - M^T) = 0`` (3 rows; absent without orientations);
- Step 2 (eq. 14-15): ``sum_i J_pos,i^T dp_i = 0`` (one row per offset).

So the two-step estimate is the root of ``psi`` (an M-estimator) and, by the
implicit function theorem, its first-order error is ``dx = -psi_x^+ psi_y dy``
with ``dy`` the measurement noise in sigma units: ``psi_y`` in closed form,
``psi_x`` by central differences of ``psi`` (2 n evaluations). The
unknowns are the parameters on optcal's datum (offsets held by convention
stay at 0: the fixed points form an orbit along them, which the datum cuts).

Everything here is batched over sessions ``S`` that share the poses (one
session in :func:`~.two_step.solve_two_step`, thousands in the statistics
over seeds), so the single-session solver and the fast path of the tests
are one computation.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from optcal.identification.identification_problem import IdentificationProblem
from optcal.kinematics.forward_kinematics import fk_jacobian
from optcal.kinematics.rigid_motion import adjoint_inverse, exp_so3, skew

__all__ = ["fixed_point_covariance", "fixed_point_equations", "fixed_point_sensitivity", "solve_fixed_points"]


def _vee_skew_part(M: np.ndarray) -> np.ndarray:
    """``vee(M - M^T)`` (..., 3) of (..., 3, 3)."""
    return np.stack(
        [M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1
    )


def _frames(problem: IdentificationProblem, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(T_world_base, T_foot_tool)`` (S, 4, 4) at parameters ``X`` (S, n)."""
    reg = problem.parameters
    out = []
    for group, T0 in (("base", problem.T_world_base0), ("tool", problem.T_foot_tool0)):
        v = X[:, reg.group_indices(group)]
        E = np.zeros((X.shape[0], 4, 4))
        E[:, :3, :3] = exp_so3(v[:, 3:])
        E[:, :3, 3] = v[:, :3]
        E[:, 3, 3] = 1.0
        out.append(T0 @ E)
    return out[0], out[1]


def _kinematics(problem: IdentificationProblem, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Limb FK and tip Jacobians at the offsets of ``X`` (S, n): (S N, 4, 4), (S N, 6, n_joints)."""
    reg, chain = problem.parameters, problem.chain
    off = reg.group_indices("offset")
    joints = [chain.joint_names.index(reg[i].joint) for i in off]
    t = np.broadcast_to(problem.q_rad, (X.shape[0],) + problem.q_rad.shape).copy()
    t[:, :, joints] += X[:, None, off]
    return fk_jacobian(chain, t.reshape(X.shape[0] * problem.n_poses, -1))


class _Terms:
    """The pieces of ``psi`` at parameters ``X`` (S, n) and measurements ``T_exp`` (S, N, 4, 4)."""

    def __init__(
        self,
        problem: IdentificationProblem,
        X: np.ndarray,
        T_exp: np.ndarray,
        kinematics: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        reg, chain = problem.parameters, problem.chain
        off = reg.group_indices("offset")
        joints = [chain.joint_names.index(reg[i].joint) for i in off]
        S, N = X.shape[0], problem.n_poses
        if kinematics is None:
            kinematics = _kinematics(problem, X)
        T_bf, J_tip = kinematics
        T_wb, T_ft = _frames(problem, X)
        T_bt = T_bf.reshape(S, N, 4, 4) @ T_ft[:, None]
        J_tool = (adjoint_inverse(T_ft)[:, None] @ J_tip.reshape(S, N, 6, -1)[..., joints])[..., :3, :]
        self.R_wb_T = np.swapaxes(T_wb[:, :3, :3], 1, 2)  # (S, 3, 3)
        self.p_r = T_bt[..., :3, 3]  # (S, N, 3)
        self.R_r = T_bt[..., :3, :3]  # (S, N, 3, 3)
        self.J_pos = self.R_r @ J_tool  # (S, N, 3, k) [m/rad]
        p_d = np.einsum("sij,snj->sni", self.R_wb_T, T_exp[..., :3, 3] - T_wb[:, None, :3, 3])
        self.dp = p_d - self.p_r
        self.P = np.swapaxes(self.R_r, -1, -2) @ (self.R_wb_T[:, None] @ T_exp[..., :3, :3])  # R_r^T R_d
        self.use_orientation = problem.use_orientation

    def psi(self) -> np.ndarray:
        """(S, 9 [+3] + k) estimating equations."""
        dp = self.dp
        rows = [
            dp.sum(1),
            np.cross(self.p_r, dp).sum(1),  # [p_r x]^T^T dp = p_r x dp
            np.einsum("snji,snj->si", self.R_r, dp),
        ]
        if self.use_orientation:
            rows.append(_vee_skew_part(self.P.mean(1)))
        rows.append(np.einsum("snjk,snj->sk", self.J_pos, dp))
        return np.concatenate(rows, axis=1)

    def psi_y(self, sigma_position_m: float, sigma_orientation_rad: float) -> np.ndarray:
        """(S, m, N * rows_per_pose) derivative of ``psi`` in the noise (sigma units, pose-major).

        Position noise ``p_measured + sigma e_k`` moves ``dp_i`` by ``sigma R_wb^T e_k``;
        orientation noise ``R_measured Exp(sigma e_k)`` moves ``R_r^T R_d`` by ``sigma P_i [e_k]x``.
        """
        S, N = self.dp.shape[:2]
        B = sigma_position_m * self.R_wb_T[:, None]  # d dp_i / d y_i: (S, 1, 3, 3)
        blocks = [
            np.broadcast_to(B, (S, N, 3, 3)),
            skew(self.p_r) @ B,
            np.swapaxes(self.R_r, -1, -2) @ B,
        ]
        if self.use_orientation:
            blocks.append(np.zeros((S, N, 3, 3)))
        blocks.append(np.swapaxes(self.J_pos, -1, -2) @ B)
        pos = np.concatenate(blocks, axis=2)  # (S, N, m, 3)
        if not self.use_orientation:
            return np.swapaxes(pos, 1, 2).reshape(S, pos.shape[2], N * 3)
        ori = np.zeros_like(pos)
        r = 9
        E = skew(np.eye(3))  # (3, 3, 3): [e_k]x
        ori[:, :, r : r + 3, :] = np.swapaxes(
            _vee_skew_part(self.P[:, :, None] @ E) * (sigma_orientation_rad / N), 2, 3
        )
        both = np.concatenate([pos, ori], axis=3)  # (S, N, m, 6): per pose positions then rotations
        return np.swapaxes(both, 1, 2).reshape(S, pos.shape[2], N * 6)


def fixed_point_equations(
    problem: IdentificationProblem, X: npt.ArrayLike, T_exp: npt.ArrayLike
) -> np.ndarray:
    """``psi`` (S, m) at parameters ``X`` (S, n) [SI] and measurements ``T_exp`` (S, N, 4, 4)."""
    return _Terms(problem, np.atleast_2d(X), np.asarray(T_exp, dtype=float)).psi()


def _psi_x(
    problem: IdentificationProblem,
    X: np.ndarray,
    T_exp: np.ndarray,
    unknowns: Sequence[int] | np.ndarray,
    h: float = 1e-7,
) -> np.ndarray:
    """(S, m, len(unknowns)) by forward differences (the limb's FK reused where offsets stay).

    ``psi`` is smooth on the scale of ``h`` [m, rad]: the truncation error, about ``h`` relative
    (1e-7), is far below what a covariance needs, and it halves the work of central differences.
    """
    offsets = set(problem.parameters.group_indices("offset").tolist())
    kin = _kinematics(problem, X)
    psi0 = _Terms(problem, X, T_exp, kin).psi()
    cols = []
    for k in unknowns:
        E = np.zeros(X.shape[1])
        E[k] = h
        cols.append((_Terms(problem, X + E, T_exp, None if k in offsets else kin).psi() - psi0) / h)
    return np.stack(cols, axis=2)


def fixed_point_sensitivity(
    problem: IdentificationProblem,
    X: npt.ArrayLike,
    T_exp: npt.ArrayLike,
    unknowns: Sequence[int] | np.ndarray,
) -> np.ndarray:
    """``D = -psi_x^+ psi_y`` (S, len(unknowns), N * rows_per_pose): the fixed point's first-order
    change per unit of noise (sigma units; per pose: world-axis positions, then the rotation
    vector of ``R_measured Exp(.)``), the other parameters held."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    T_exp = np.asarray(T_exp, dtype=float)
    unknowns = np.asarray(unknowns, dtype=int)
    noise = problem.noise
    psi_y = _Terms(problem, X, T_exp).psi_y(noise.sigma_position_m, noise.sigma_orientation_rad)
    return -np.linalg.pinv(_psi_x(problem, X, T_exp, unknowns), rcond=1e-10) @ psi_y


def fixed_point_covariance(
    problem: IdentificationProblem, X: npt.ArrayLike, T_exp: np.ndarray, unknowns: Sequence[int] | np.ndarray
) -> np.ndarray:
    """First-order covariance (S, n, n) [SI] of the two-step fixed point at ``X`` (S, n).

    ``unknowns``: indices of the parameters the equations solve for (the
    rest held); their block is ``D D^T`` (:func:`fixed_point_sensitivity`);
    other rows and columns are 0.
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    unknowns = np.asarray(unknowns, dtype=int)
    D = fixed_point_sensitivity(problem, X, T_exp, unknowns)
    C = np.zeros((X.shape[0], X.shape[1], X.shape[1]))
    C[:, unknowns[:, None], unknowns[None, :]] = D @ np.swapaxes(D, 1, 2)
    return C


def solve_fixed_points(
    problem: IdentificationProblem,
    T_exp: npt.ArrayLike,
    unknowns: Sequence[int] | np.ndarray,
    x0: npt.ArrayLike | None = None,
    tol: float = 1e-12,
    max_iterations: int = 50,
) -> tuple[np.ndarray, np.ndarray]:
    """Roots of ``psi`` for many sessions at once: ``(X (S, n), converged (S,))``.

    The fast path for statistics over seeds: the same fixed point as the
    alternation (the one near ``x0``: start there, e.g. at the truth), not its
    path. A chord (simplified Newton) iteration, ``psi_x`` taken once at
    ``x0`` on the first session (linear convergence at the rate of the
    Jacobian's change over the spread of the estimates), then Newton's method
    for the sessions still moving after half of ``max_iterations``. ``T_exp`` (S, N, 4, 4);
    ``x0`` (n,) or one start per session (S, n) (default zeros; the Jacobian
    is taken at the first); converged when every increment is below ``tol`` (m, rad).
    A session whose iterates leave the finite numbers (no fixed point near its
    start: the iteration diverges) stops there, not converged.
    """
    T_exp = np.asarray(T_exp, dtype=float)
    S = T_exp.shape[0]
    unknowns = np.asarray(unknowns, dtype=int)
    x0 = problem.zero() if x0 is None else np.asarray(x0, dtype=float)
    X = np.tile(x0, (S, 1)) if x0.ndim == 1 else x0.copy()
    K = np.linalg.pinv(_psi_x(problem, X[:1], T_exp[:1], unknowns)[0], rcond=1e-10)
    done = np.zeros(S, dtype=bool)
    diverged = np.zeros(S, dtype=bool)
    for k in range(max_iterations):
        todo = np.flatnonzero(~done & ~diverged)
        if not todo.size:
            break
        Xt, Tt = X[todo], T_exp[todo]
        with np.errstate(all="ignore"):  # a diverging session overflows: caught below
            if k < max_iterations // 2:
                step = -_Terms(problem, Xt, Tt).psi() @ K.T
            else:  # sessions the chord leaves behind (estimates far from x0): Newton's method
                J = _psi_x(problem, Xt, Tt, unknowns)
                finite = np.isfinite(J).all(axis=(1, 2))
                step = np.full((todo.size, unknowns.size), np.nan)
                if finite.any():
                    Jp = np.linalg.pinv(J[finite], rcond=1e-10)
                    step[finite] = -(Jp @ _Terms(problem, Xt[finite], Tt[finite]).psi()[..., None])[..., 0]
        bad = ~np.isfinite(step).all(axis=1) | (np.abs(step).max(axis=1, initial=0.0) > 1e3)
        diverged[todo[bad]] = True
        step[bad] = 0.0
        X[todo[:, None], unknowns[None, :]] += step
        done[todo] = ~bad & (np.abs(step).max(axis=1) < tol)
    return X, done & ~diverged
