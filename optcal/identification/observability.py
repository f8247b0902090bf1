"""Observability indices of an identification problem (DOMAIN.md "Indices").

All on the noise-weighted Jacobian ``J`` of the determined (estimated)
parameters with the prior rows added. Scaling, stated in every output:
- O1-O4 and the condition number: each column scaled to unit norm (scale-free,
  as Sun & Hollerbach);
- D (``log det J^T J``) and A (``trace (J^T J)^-1``): unscaled, SI units
  (rad, m) of the parameters.
Singular values are those of ``J`` (never of ``J^T J``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from optcal.files.json_document import JsonObject
from optcal.identification.identifiability import Identifiability, analyse_identifiability
from optcal.identification.identification_problem import IdentificationProblem

__all__ = ["SCALING", "ObservabilityIndices", "indices_of_jacobian", "observability"]

SCALING = {
    "O1, O2, O3, O4, condition_number": "noise-weighted Jacobian of the determined parameters with priors, "
    "columns scaled to unit norm",
    "D, A": "noise-weighted Jacobian of the determined parameters with priors, unscaled (SI: rad, m)",
}


@dataclass(frozen=True)
class ObservabilityIndices:
    """Observability of a pose set.

    Attributes:
        names: the determined parameters the indices are computed on.
        n_poses: number of poses N.
        singular_values: (m,) of the column-scaled J, descending.
        O1: ``(s1 … sm)^(1/m) / sqrt(N)`` (Borm-Menq), scaled.
        O2: ``sm / s1`` (inverse condition number), scaled.
        O3: ``sm`` (E-optimality), scaled.
        O4: ``sm^2 / s1`` (noise amplification, Nahvi-Hollerbach), scaled.
        condition_number: ``s1 / sm`` of the scaled J (well below 100 is the usual bar).
        log_det: D-optimality ``log det J^T J``, unscaled SI.
        A: A-optimality ``trace (J^T J)^-1``, unscaled SI [rad^2 and m^2 summed].
    """

    names: tuple[str, ...]
    n_poses: int
    singular_values: np.ndarray
    O1: float
    O2: float
    O3: float
    O4: float
    condition_number: float
    log_det: float
    A: float

    def to_json(self) -> JsonObject:
        return {
            "parameters": list(self.names),
            "n_poses": self.n_poses,
            "O1": self.O1,
            "O2": self.O2,
            "O3": self.O3,
            "O4": self.O4,
            "condition_number": self.condition_number,
            "D_log_det": self.log_det,
            "A_trace_inverse": self.A,
            "singular_values_scaled": [float(v) for v in self.singular_values],
            "scaling": SCALING,
        }


def indices_of_jacobian(J: np.ndarray, names: Sequence[str], n_poses: int) -> ObservabilityIndices:
    """Indices of a stacked, noise-weighted Jacobian with prior rows (rows, m)."""
    norms = np.linalg.norm(J, axis=0)
    s = np.linalg.svd(J / np.where(norms > 0, norms, 1.0), compute_uv=False)
    sign, log_det = np.linalg.slogdet(J.T @ J)
    s_min, s_max = float(s[-1]), float(s[0])
    with np.errstate(divide="ignore"):
        o1 = float(np.exp(np.mean(np.log(s))) / np.sqrt(max(n_poses, 1))) if s_min > 0 else 0.0
    sv_unscaled = np.linalg.svd(J, compute_uv=False)
    A = float(np.sum(1.0 / sv_unscaled**2)) if sv_unscaled[-1] > 0 else float("inf")
    return ObservabilityIndices(
        names=tuple(names),
        n_poses=n_poses,
        singular_values=s,
        O1=o1,
        O2=s_min / s_max,
        O3=s_min,
        O4=s_min**2 / s_max,
        condition_number=s_max / s_min if s_min > 0 else float("inf"),
        log_det=float(log_det) if sign > 0 else float("-inf"),
        A=A,
    )


def observability(
    problem: IdentificationProblem,
    x: np.ndarray | None = None,
    identifiability: Identifiability | None = None,
) -> ObservabilityIndices:
    """Indices of ``problem`` at ``x`` (default nominal) on its determined parameters."""
    x = problem.zero() if x is None else x
    ident = analyse_identifiability(problem, x) if identifiability is None else identifiability
    est = np.flatnonzero(ident.estimated)
    J = problem.jacobian(x)[:, est]
    return indices_of_jacobian(J, [problem.parameters.names[i] for i in est], problem.n_poses)
