"""Solvers of the identification problem.

- ``lm``: joint weighted nonlinear least squares over every estimated
  parameter (scipy), priors as pseudo-observations.
"""

from __future__ import annotations

from .covariance import finish_result
from .lm import solve_lm

__all__ = ["SOLVERS", "finish_result", "solve_lm"]

SOLVERS = {"lm": solve_lm}
