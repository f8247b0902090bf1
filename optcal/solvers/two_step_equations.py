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
with ``dy`` the measurement noise in sigma units: ``psi_y`` and ``psi_x`` in
closed form (:mod:`.two_step_terms`). The
unknowns are the parameters on optcal's datum (offsets held by convention
stay at 0: the fixed points form an orbit along them, which the datum cuts).

Everything here is batched over sessions ``S`` that share the poses (one
session in :func:`~.two_step.solve_two_step`, thousands in the statistics
over seeds), so the single-session solver and the fast path of the tests
are one computation. ``q_rad`` (S, N, n_joints), where given, gives each
session its own joint readings (placements of one recipe: the poses differ,
the model, the frames' nominal and the noise are the problem's).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from optcal.identification.identification_problem import IdentificationProblem
from optcal.kinematics.forward_kinematics import fk
from optcal.solvers.two_step_terms import EstimatingTerms, frames, joint_readings

__all__ = [
    "fixed_point_covariance",
    "fixed_point_equations",
    "fixed_point_sensitivity",
    "model_poses",
    "solve_fixed_points",
]


def model_poses(
    problem: IdentificationProblem, X: npt.ArrayLike, q_rad: npt.ArrayLike | None = None
) -> np.ndarray:
    """The model's tool poses ``T_world_tool`` (S, N, 4, 4) at parameters ``X`` (S, n) [SI]: each
    session's :meth:`~optcal.identification.identification_problem.IdentificationProblem.predict`
    (the two-step's model: offsets, base and tool), the limb's FK in one batch."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    S, N = X.shape[0], problem.n_poses
    cols = problem.columns
    t = joint_readings(problem, S, q_rad).copy()
    t[:, :, cols.offset_joints] += X[:, None, cols.offset]
    T_bf = fk(problem.chain, t.reshape(S * N, -1), problem.backend).reshape(S, N, 4, 4)
    reg = problem.parameters
    T_wb = frames(problem.T_world_base0, X[:, reg.group_indices("base")])
    T_ft = frames(problem.T_foot_tool0, X[:, reg.group_indices("tool")])
    return T_wb[:, None] @ T_bf @ T_ft[:, None]


def fixed_point_equations(
    problem: IdentificationProblem, X: npt.ArrayLike, T_exp: npt.ArrayLike, q_rad: npt.ArrayLike | None = None
) -> np.ndarray:
    """``psi`` (S, m) at parameters ``X`` (S, n) [SI] and measurements ``T_exp`` (S, N, 4, 4)."""
    return EstimatingTerms(problem, np.atleast_2d(X), np.asarray(T_exp, dtype=float), q_rad=q_rad).psi()


# pose rows per batch of the parameter derivative (bounds the memory of many sessions)
_BATCH_ROWS = 1 << 16


def _batched_terms(
    problem: IdentificationProblem,
    X: np.ndarray,
    T_exp: np.ndarray,
    unknowns: np.ndarray,
    q_rad: npt.ArrayLike | None,
    also: str,
) -> tuple[np.ndarray, np.ndarray]:
    """``(psi_x (S, m, K), other)`` from one :class:`~.two_step_terms.EstimatingTerms` per batch of
    sessions: ``other`` is ``psi`` (S, m) where ``also == "psi"``, ``psi_y`` (S, m, N * rows) where
    ``also == "psi_y"`` (the terms at one point built once, not once per quantity)."""
    per_batch = max(1, _BATCH_ROWS // (problem.n_poses * max(1, unknowns.size)))
    q = joint_readings(problem, X.shape[0], q_rad)
    noise = problem.noise
    parts, others = [], []
    for lo in range(0, X.shape[0], per_batch):
        terms = EstimatingTerms(problem, X[lo : lo + per_batch], T_exp[lo : lo + per_batch], q_rad=q[lo : lo + per_batch])
        parts.append(terms.psi_x(unknowns))
        if also == "psi":
            others.append(terms.psi())
        else:
            others.append(terms.psi_y(noise.sigma_position_m, noise.sigma_orientation_rad))
    return np.concatenate(parts), np.concatenate(others)


def _psi_x(
    problem: IdentificationProblem,
    X: np.ndarray,
    T_exp: np.ndarray,
    unknowns: Sequence[int] | np.ndarray,
    q_rad: npt.ArrayLike | None = None,
) -> np.ndarray:
    """(S, m, len(unknowns)): ``psi``'s derivative in the unknowns, in closed form
    (:meth:`~.two_step_terms.EstimatingTerms.psi_x`), in batches of sessions."""
    unknowns = np.asarray(unknowns, dtype=int)
    per_batch = max(1, _BATCH_ROWS // (problem.n_poses * max(1, unknowns.size)))
    q = joint_readings(problem, X.shape[0], q_rad)
    return np.concatenate(
        [
            EstimatingTerms(problem, X[lo : lo + per_batch], T_exp[lo : lo + per_batch], q_rad=q[lo : lo + per_batch]).psi_x(unknowns)
            for lo in range(0, X.shape[0], per_batch)
        ]
    )


def fixed_point_sensitivity(
    problem: IdentificationProblem,
    X: npt.ArrayLike,
    T_exp: npt.ArrayLike,
    unknowns: Sequence[int] | np.ndarray,
    q_rad: npt.ArrayLike | None = None,
) -> np.ndarray:
    """``D = -psi_x^+ psi_y`` (S, len(unknowns), N * rows_per_pose): the fixed point's first-order
    change per unit of noise (sigma units; per pose: world-axis positions, then the rotation
    vector of ``R_measured Exp(.)``), the other parameters held."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    T_exp = np.asarray(T_exp, dtype=float)
    unknowns = np.asarray(unknowns, dtype=int)
    psi_x, psi_y = _batched_terms(problem, X, T_exp, unknowns, q_rad, "psi_y")
    return -np.linalg.pinv(psi_x, rcond=1e-10) @ psi_y


def fixed_point_covariance(
    problem: IdentificationProblem,
    X: npt.ArrayLike,
    T_exp: npt.ArrayLike,
    unknowns: Sequence[int] | np.ndarray,
    q_rad: npt.ArrayLike | None = None,
) -> np.ndarray:
    """First-order covariance (S, n, n) [SI] of the two-step fixed point at ``X`` (S, n).

    ``unknowns``: indices of the parameters the equations solve for (the
    rest held); their block is ``D D^T`` (:func:`fixed_point_sensitivity`);
    other rows and columns are 0.
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    unknowns = np.asarray(unknowns, dtype=int)
    D = fixed_point_sensitivity(problem, X, T_exp, unknowns, q_rad)
    C = np.zeros((X.shape[0], X.shape[1], X.shape[1]))
    C[:, unknowns[:, None], unknowns[None, :]] = D @ np.swapaxes(D, 1, 2)
    return C


def _chord_steps(psi: np.ndarray, K: np.ndarray) -> np.ndarray:
    """``-K psi`` per session (S, k): one chord matrix ``K`` (k, m) for all, or one each (S, k, m)."""
    if K.ndim == 2:
        return -psi @ K.T
    return -(psi.reshape(psi.shape[0], 1, -1) @ np.swapaxes(K, 1, 2))[:, 0]


def solve_fixed_points(
    problem: IdentificationProblem,
    T_exp: npt.ArrayLike,
    unknowns: Sequence[int] | np.ndarray,
    x0: npt.ArrayLike | None = None,
    tol: float = 1e-12,
    max_iterations: int = 50,
    q_rad: npt.ArrayLike | None = None,
    chord_per_session: bool = False,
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
    start: the iteration diverges) stops there, not converged. ``chord_per_session``
    (implied by ``q_rad``, each session's own poses): each session's chord matrix at its own
    start, as if each were solved alone.
    """
    T_exp = np.asarray(T_exp, dtype=float)
    S = T_exp.shape[0]
    unknowns = np.asarray(unknowns, dtype=int)
    x0 = problem.zero() if x0 is None else np.asarray(x0, dtype=float)
    X = np.tile(x0, (S, 1)) if x0.ndim == 1 else x0.copy()
    q = joint_readings(problem, S, q_rad)
    psi_start = None  # psi at the start where its terms are built for the chord matrices anyway
    if chord_per_session or q_rad is not None:
        J_start, psi_start = _batched_terms(problem, X, T_exp, unknowns, q, "psi")
        K = np.linalg.pinv(J_start, rcond=1e-10)
    else:
        K = np.linalg.pinv(_psi_x(problem, X[:1], T_exp[:1], unknowns)[0], rcond=1e-10)
    done = np.zeros(S, dtype=bool)
    diverged = np.zeros(S, dtype=bool)
    for k in range(max_iterations):
        todo = np.flatnonzero(~done & ~diverged)
        if not todo.size:
            break
        Xt, Tt, qt = X[todo], T_exp[todo], q[todo]
        with np.errstate(all="ignore"):  # a diverging session overflows: caught below
            if k < max_iterations // 2:
                psi = psi_start if k == 0 and psi_start is not None else EstimatingTerms(problem, Xt, Tt, q_rad=qt).psi()
                step = _chord_steps(psi, K if K.ndim == 2 else K[todo])
            else:  # sessions the chord leaves behind (estimates far from x0): Newton's method
                J, psi = _batched_terms(problem, Xt, Tt, unknowns, qt, "psi")
                finite = np.isfinite(J).all(axis=(1, 2))
                step = np.full((todo.size, unknowns.size), np.nan)
                if finite.any():
                    Jp = np.linalg.pinv(J[finite], rcond=1e-10)
                    step[finite] = -(Jp @ psi[finite][..., None])[..., 0]
        bad = ~np.isfinite(step).all(axis=1) | (np.abs(step).max(axis=1, initial=0.0) > 1e3)
        diverged[todo[bad]] = True
        step[bad] = 0.0
        X[todo[:, None], unknowns[None, :]] += step
        done[todo] = ~bad & (np.abs(step).max(axis=1) < tol)
    return X, done & ~diverged
