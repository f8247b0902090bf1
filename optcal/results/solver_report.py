"""How a solver ended: status, evaluations, and the convergence check (never assumed)."""

from __future__ import annotations

from dataclasses import dataclass

from optcal.files.json_document import JsonObject

__all__ = ["SolverReport"]


@dataclass(frozen=True)
class SolverReport:
    """How the solver ended. ``converged`` is checked, never assumed.

    Attributes:
        converged: solver status OK and a final Gauss-Newton step below
            ``1e-3`` of every parameter's std.
        status: the backend's status code; message: its words.
        n_evaluations: residual evaluations; n_jacobians: Jacobian evaluations.
        final_step_over_std: max over parameters of |GN step at the solution| / std.
        optimality: infinity norm of the gradient at the solution.
    """

    method: str
    converged: bool
    status: int
    message: str
    n_evaluations: int
    n_jacobians: int
    final_step_over_std: float
    optimality: float
    iterations: int | None = None

    def to_json(self) -> JsonObject:
        return {
            "status": self.status,
            "message": self.message,
            "n_evaluations": self.n_evaluations,
            "n_jacobians": self.n_jacobians,
            "iterations": self.iterations,
            "final_step_over_std": self.final_step_over_std,
            "optimality": self.optimality,
        }
