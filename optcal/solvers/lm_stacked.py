"""Levenberg-Marquardt on the stacked R factor, for data sets too large for a dense Jacobian.

Each iteration accumulates the R factor of ``[J r]`` over pose chunks
(:func:`optcal.identification.stacked_qr.stacked_r`) and takes the damped step

    min_d |R_J d + c|^2 + lambda |D d|^2

(``D``: the Jacobian's column norms, as MINPACK's ``x_scale="jac"``), so
memory stays at one chunk whatever the number of poses. The damping follows
the gain ratio (accept and relax above 0.75, tighten below 0.25). It stops
when the Gauss-Newton step is below :data:`STOP_STEP` of every std, far below
the 1e-3 convergence test of :mod:`.covariance`, so the estimate agrees with
the dense MINPACK solve to a small fraction of its std.

The start comes from the same solve on an evenly spread subset of a twentieth of
the poses (:data:`WARM_START_FRACTION`, at least :data:`WARM_START_POSES`): near
the optimum, the full data need only two or three Gauss-Newton passes (at 10^6
poses three from a start on 50 000, four from one on 5 000: each full pass costs
what twenty passes over the subset do).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.stacked_qr import stacked_r

__all__ = ["KEEP_JACOBIANS_BYTES", "STOP_STEP", "WARM_START_FRACTION", "WARM_START_POSES", "StackedSolution", "solve_stacked"]

STOP_STEP = 1e-7  # stop when |Gauss-Newton step| < STOP_STEP * std for every parameter
FTOL = 1e-12  # or when the actual and predicted relative decreases are both below it (MINPACK's ftol)
WARM_START_POSES = 5_000
WARM_START_FRACTION = 0.05
# The chunks' Jacobians of the latest pass are kept (for the finish's outlier test: no pass of its
# own) while they take at most this much; a trial pass holds a second set (10^5 full poses, 16
# columns: 77 MB each; 10^6: 768 MB, not kept)
KEEP_JACOBIANS_BYTES = 200 * 2**20


@dataclass(frozen=True)
class StackedSolution:
    """The stacked solve's end point.

    Attributes:
        x: (n,) parameters [SI]; status: 1 stopped on the step test, 2 on the decrease
            test, 0 evaluation cap hit.
        message: words; n_evaluations: residual (and Jacobian) passes over the full data.
        R: (k + 1, k + 1) the R factor of ``[J r]`` at ``x`` (estimated columns).
        errors: the pose errors at ``x`` (position (N, 3 or 3K) [m], orientation (N, 3) [rad]),
            as :meth:`~optcal.identification.identification_problem.IdentificationProblem.pose_errors`
            gives them: computed with ``R``, kept for the finish.
        jacobians: each pose chunk's data Jacobian on the estimated columns at ``x`` (computed with
            ``R``), or None where they would take more than :data:`KEEP_JACOBIANS_BYTES`.
    """

    x: np.ndarray
    status: int
    message: str
    n_evaluations: int
    R: np.ndarray
    errors: tuple[np.ndarray, np.ndarray]
    jacobians: list[np.ndarray] | None = None


def _gn_step_over_std(R: np.ndarray) -> float:
    RJ, c = R[:-1, :-1], R[:-1, -1]
    d = np.linalg.lstsq(RJ, -c, rcond=None)[0]
    inv = np.linalg.pinv(RJ)
    std = np.sqrt(np.sum(inv**2, axis=1))  # sqrt diag (R^T R)^-1
    return float(np.max(np.abs(d) / np.where(std > 0, std, np.inf))) if d.size else 0.0


Errors = list[tuple[np.ndarray, np.ndarray]]  # each chunk's pose errors


def _solve(
    problem: IdentificationProblem, x0: np.ndarray, est: np.ndarray, max_evaluations: int, finish: bool = True
) -> tuple[np.ndarray, int, str, int, np.ndarray, Errors, list[np.ndarray] | None]:
    x = x0.copy()
    errors: Errors = []
    keep = finish and problem.n_data_rows * est.size * 8 <= KEEP_JACOBIANS_BYTES  # (not for the warm start)
    J: list[np.ndarray] | None = [] if keep else None
    R = stacked_r(problem, x, est, errors=errors, jacobians=J)
    n_eval = 1
    cost = float(R[:, -1] @ R[:, -1])  # |r|^2 = |c|^2 + rho^2
    D = np.linalg.norm(R[:-1, :-1], axis=0)
    lam = 1e-6
    while True:
        RJ, c = R[:-1, :-1], R[:-1, -1]
        if _gn_step_over_std(R) < STOP_STEP:
            return x, 1, f"Gauss-Newton step below {STOP_STEP:g} std", n_eval, R, errors, J
        if n_eval >= max_evaluations:
            return x, 0, f"stopped at the cap of {max_evaluations} evaluations", n_eval, R, errors, J
        D = np.maximum(D, np.linalg.norm(RJ, axis=0))
        A = np.vstack([RJ, np.sqrt(lam) * np.diag(np.where(D > 0, D, 1.0))])
        d = np.linalg.lstsq(A, -np.concatenate([c, np.zeros(est.size)]), rcond=None)[0]
        trial = x.copy()
        trial[est] += d
        trial_errors: Errors = []
        J_trial: list[np.ndarray] | None = [] if keep else None
        R_trial = stacked_r(problem, trial, est, errors=trial_errors, jacobians=J_trial)
        n_eval += 1
        cost_trial = float(R_trial[:, -1] @ R_trial[:, -1])
        predicted = float(c @ c - np.sum((RJ @ d + c) ** 2))  # the linear model's decrease
        gain = (cost - cost_trial) / predicted if predicted > 0 and np.isfinite(cost_trial) else -1.0
        small = predicted <= FTOL * cost and abs(cost - cost_trial) <= FTOL * cost
        if np.isfinite(cost_trial) and cost_trial <= cost:
            x, R, cost, errors, J = trial, R_trial, cost_trial, trial_errors, J_trial
        del J_trial
        if small:  # the decrease left is at rounding level
            return x, 2, f"relative decrease below {FTOL:g}", n_eval, R, errors, J
        if gain > 0.75:
            lam = max(lam / 3.0, 1e-12)
        elif gain < 0.25:
            lam = min(lam * 4.0, 1e12)


def solve_stacked(
    problem: IdentificationProblem, x0: npt.ArrayLike, est: npt.ArrayLike, max_evaluations: int = 200
) -> StackedSolution:
    """Minimise ``|r(x)|^2`` over the columns ``est`` from ``x0`` (the rest held), chunk-wise.

    Args:
        x0: (n,) start [SI]. est: indices of the estimated parameters.
        max_evaluations: cap on the full-data passes; hitting it is status 0 (not converged).
    """
    x0 = np.asarray(x0, dtype=float)
    est = np.asarray(est, dtype=int)
    start = x0
    warm = max(WARM_START_POSES, int(WARM_START_FRACTION * problem.n_poses))
    if problem.n_poses > 2 * warm:
        keep = np.linspace(0, problem.n_poses - 1, warm).round().astype(int)
        start = _solve(problem.subset(keep), x0, est, max_evaluations, finish=False)[0]
    x, status, message, n_eval, R, errors, J = _solve(problem, start, est, max_evaluations)
    # the chunks' errors joined: the whole set's, as pose_errors gives them
    e_pos = np.concatenate([p for p, _ in errors])
    e_ori = np.concatenate([o for _, o in errors])
    return StackedSolution(x, status, message, n_eval, R, (e_pos, e_ori), J)
