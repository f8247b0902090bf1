"""Solvers of the identification problem.

- ``lm``: joint weighted nonlinear least squares over every estimated
  parameter (scipy), priors as pseudo-observations;
- ``two-step``: the paper's alternating algorithm, the baseline to compare with.
"""

from __future__ import annotations

from collections.abc import Callable

from optcal.results.calibration_result import CalibrationResult
from optcal.solvers.covariance import finish_result
from optcal.solvers.lm import solve_lm
from optcal.solvers.two_step import solve_two_step

__all__ = ["SOLVERS", "finish_result", "solve_lm", "solve_two_step"]

SOLVERS: dict[str, Callable[..., CalibrationResult]] = {"lm": solve_lm, "two-step": solve_two_step}
