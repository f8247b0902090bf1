"""Solver ``lm``: joint weighted nonlinear least squares (scipy ``least_squares``).

Minimises ``|r(x)|^2`` over the estimated parameters (the datum rule holds
the rest at nominal), with the analytic Jacobian and the prior rows as
pseudo-observations. Levenberg-Marquardt (MINPACK); robust losses on the
data rows by iteratively reweighted least squares around it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from optcal.errors import ArgumentError
from optcal.identification.identifiability import Identifiability, analyse_identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.stacked_qr import is_large
from optcal.results.calibration_result import CalibrationResult
from optcal.results.outliers import LOSSES, loss_weights
from optcal.solvers.covariance import finish_result
from optcal.solvers.evaluations import Evaluations
from optcal.solvers.lm_stacked import solve_stacked

if TYPE_CHECKING:  # scipy-stubs names least_squares' result (status, message, nfev) only in its own module
    from scipy.optimize._lsq.least_squares import OptimizeResult as LeastSquaresResult

__all__ = ["solve_lm"]

# MINPACK Levenberg-Marquardt, scaled by the Jacobian's columns, run to machine-level tolerances

def solve_lm(
    problem: IdentificationProblem,
    identifiability: Identifiability | None = None,
    x0: npt.ArrayLike | None = None,
    std_from: str = "model",
    max_evaluations: int = 200,
    start: str | None = None,
    loss: str = "linear",
    stacked: bool | None = None,
    evaluations: Evaluations | None = None,
) -> CalibrationResult:
    """Solve ``problem`` jointly over all estimated parameters.

    Args:
        problem: the built identification problem (with measurements).
        identifiability: precomputed analysis (default: computed at ``x0``).
        x0: (n,) start in SI (default: nominal, all zeros).
        std_from: ``"model"`` or ``"residuals"`` (see :mod:`.covariance`).
        max_evaluations: cap on residual evaluations; hitting it is reported as not converged.
        loss: ``"linear"`` (MINPACK LM) or a robust loss ``"huber"``, ``"soft_l1"``,
            ``"cauchy"`` (scipy TRF) on the data rows, scale ``ROBUST_SCALE`` sigma.
        stacked: solve on the R factor accumulated over pose chunks (:mod:`.lm_stacked`, memory of one chunk), not
            MINPACK; default: above :data:`~optcal.identification.stacked_qr.DENSE_MAX_ROWS` rows, linear loss only.
        evaluations: its :class:`~optcal.solvers.evaluations.Evaluations` with what was evaluated already (at ``x0``).
    """
    if loss not in LOSSES:
        raise ArgumentError("loss", f"must be one of {', '.join(LOSSES)}, got '{loss}'")
    x0 = problem.zero() if x0 is None else np.asarray(x0, dtype=float)
    ident = analyse_identifiability(problem, x0) if identifiability is None else identifiability
    est = np.flatnonzero(ident.estimated)
    counts, evaluations = {"f": 0, "j": 0}, Evaluations.of(problem, evaluations)  # the finish reuses its points

    def full(z: np.ndarray) -> np.ndarray:
        x = x0.copy()
        x[est] = z
        return x

    def fun(z: np.ndarray) -> np.ndarray:
        counts["f"] += 1
        return evaluations.residual(full(z)).copy()  # scipy's own copy: the kept one stays as computed

    def jac(z: np.ndarray) -> np.ndarray:
        counts["j"] += 1
        return evaluations.jacobian(full(z), est).copy()

    if stacked is None:
        stacked = loss == "linear" and is_large(problem)
    if stacked and loss != "linear":
        raise ArgumentError("loss", f"'{loss}' needs the dense solver; the stacked one fits the linear loss only")
    if stacked:
        return _solve_stacked_lm(problem, ident, x0, est, max_evaluations, std_from, start, evaluations)
    sol: LeastSquaresResult
    if loss == "linear":
        sol = _minpack(fun, x0[est], jac, max_evaluations)
    else:
        m_data = problem.n_data_rows

        def fun_robust(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            # the loss acts on the data rows only: priors stay quadratic
            r = fun(z)
            w = np.ones_like(r)
            w[:m_data] = loss_weights(r[:m_data], loss)
            return r, w

        sol = _robust(fun_robust, jac, x0[est], max_evaluations)
    return finish_result(
        problem,
        ident,
        full(sol.x),
        x0,
        "lm",
        sol.status,
        sol.message,
        counts["f"], counts["j"],
        iterations=counts["j"],  # MINPACK evaluates one Jacobian per iteration
        std_from=std_from,
        start=start,
        loss=loss,
        evaluations=evaluations,
    )


def _solve_stacked_lm(
    problem: IdentificationProblem,
    ident: Identifiability,
    x0: np.ndarray,
    est: np.ndarray,
    max_evaluations: int,
    std_from: str,
    start: str | None,
    evaluations: Evaluations,
) -> CalibrationResult:
    """LM on the R factor accumulated over pose chunks (:mod:`.lm_stacked`), finished from it."""
    big = solve_stacked(problem, x0, est, max_evaluations)
    evaluations.put_errors(big.x, big.errors)
    if big.jacobians is not None:
        evaluations.put_chunk_jacobians(big.x, est, big.jacobians)
    return finish_result(
        problem,
        ident,
        big.x,
        x0,
        "lm",
        big.status,
        big.message,
        big.n_evaluations,
        big.n_evaluations,
        iterations=big.n_evaluations,
        std_from=std_from,
        start=start,
        stacked=True,
        r_factor=big.R,
        evaluations=evaluations,
    )


def _minpack(
    fun: Callable[[np.ndarray], np.ndarray], z0: np.ndarray, jac: Callable[[np.ndarray], np.ndarray], max_nfev: int | None
) -> LeastSquaresResult:
    """MINPACK's Levenberg-Marquardt from ``z0``, scaled by the Jacobian's columns, to tight tolerances."""
    return least_squares(
        fun, z0, jac=jac, max_nfev=max_nfev, method="lm", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12
    )


def _robust(
    fun_weighted: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    jac: Callable[[np.ndarray], np.ndarray],
    z0: np.ndarray,
    max_evaluations: int,
) -> LeastSquaresResult:
    """Iteratively reweighted least squares with MINPACK LM inner solves.

    scipy's robust losses apply to every residual, priors included; optcal
    robustifies the data rows only, so it reweights itself: solve with the
    IRLS weights of the current solution, update them, until the estimate
    stops moving. Returns an object with ``x``, ``status``, ``message``.
    """
    z = z0.copy()
    total = 0
    for rounds in range(1, 51):
        _, w = fun_weighted(z)

        def f(zz: np.ndarray, w: np.ndarray = w) -> np.ndarray:
            return fun_weighted(zz)[0] * w

        def j(zz: np.ndarray, w: np.ndarray = w) -> np.ndarray:
            return jac(zz) * w[:, None]

        sol = _minpack(f, z, j, max_evaluations)
        total += sol.nfev
        step = np.abs(sol.x - z).max()
        z = sol.x
        if step < 1e-12 * max(1.0, np.abs(z).max()) or (rounds > 1 and step < 1e-11):
            sol.message = f"IRLS converged after {rounds} reweightings ({total} evaluations)"
            return sol
    sol.status = 0
    sol.message = f"IRLS did not settle after {rounds} reweightings"
    return sol
