"""Solver ``lm``: joint weighted nonlinear least squares (scipy ``least_squares``).

Minimises ``|r(x)|^2`` over the estimated parameters (the datum rule holds
the rest at nominal), with the analytic Jacobian and the prior rows as
pseudo-observations. Levenberg-Marquardt (MINPACK) for the plain loss;
scipy's trust-region reflective for robust losses (which MINPACK lacks).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from ..calibration_result import CalibrationResult
from ..identifiability import Identifiability, analyse_identifiability
from ..identification_problem import IdentificationProblem
from .covariance import finish_result

__all__ = ["solve_lm"]


def solve_lm(
    problem: IdentificationProblem,
    identifiability: Identifiability | None = None,
    x0=None,
    std_from: str = "model",
    max_evaluations: int = 200,
    start: str | None = None,
) -> CalibrationResult:
    """Solve ``problem`` jointly over all estimated parameters.

    Args:
        problem: the built identification problem (with measurements).
        identifiability: precomputed analysis (default: computed at ``x0``).
        x0: (n,) start in SI (default: nominal, all zeros).
        std_from: ``"model"`` or ``"residuals"`` (see :mod:`.covariance`).
        max_evaluations: cap on residual evaluations; hitting it is reported as not converged.
    """
    x0 = problem.zero() if x0 is None else np.asarray(x0, dtype=float)
    ident = analyse_identifiability(problem, x0) if identifiability is None else identifiability
    est = np.flatnonzero(ident.estimated)
    counts = {"f": 0, "j": 0}

    def full(z):
        x = x0.copy()
        x[est] = z
        return x

    def fun(z):
        counts["f"] += 1
        return problem.residual(full(z))

    def jac(z):
        counts["j"] += 1
        return problem.jacobian(full(z))[:, est]

    sol = least_squares(
        fun,
        x0[est],
        jac=jac,
        method="lm",
        x_scale="jac",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=max_evaluations,
    )
    return finish_result(
        problem,
        ident,
        full(sol.x),
        x0,
        "lm",
        sol.status,
        sol.message,
        counts["f"],
        counts["j"],
        iterations=counts["j"],  # MINPACK evaluates one Jacobian per iteration
        std_from=std_from,
        start=start,
    )
