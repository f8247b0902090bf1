"""Monte Carlo of lab sessions: the same poses, the noise model, calibrated each time.

Compares the empirical spread of each estimate with the predicted std
(Cramér-Rao from the noise model and priors). The true robot is the
problem's model at ``x_true`` (by default its nominal).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.files.json_document import JsonObject
from optcal.identification.design_information import design_information
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.solvers import solve_lm

__all__ = ["MonteCarlo", "MonteCarloParameter", "monte_carlo"]


@dataclass(frozen=True)
class MonteCarloParameter:
    """One parameter's Monte Carlo figures, in display units (deg for offsets and rotations, mm
    for translations): predicted and empirical 1-sigma, RMS error, empirical / predicted."""

    name: str
    predicted_std: float
    empirical_std: float
    rmse: float
    ratio: float


@dataclass(frozen=True)
class MonteCarlo:
    """Empirical against predicted precision.

    Attributes:
        names: the determined parameters.
        predicted_std: (m,) SI, from the information at the truth.
        empirical_std: (m,) SI, std of the estimates over the runs.
        rmse: (m,) SI, RMS error against the truth.
        n_runs: runs; n_converged: of which converged.
        to_display: (m,) SI -> display unit factors.
    """

    names: tuple[str, ...]
    predicted_std: np.ndarray
    empirical_std: np.ndarray
    rmse: np.ndarray
    n_runs: int
    n_converged: int
    to_display: np.ndarray

    def parameters(self) -> list[MonteCarloParameter]:
        """Each determined parameter's figures in display units."""
        rows = zip(
            self.names, self.predicted_std, self.empirical_std, self.rmse, self.to_display, strict=True
        )
        return [
            MonteCarloParameter(n, float(p * f), float(e * f), float(r * f), float(e / p))
            for n, p, e, r, f in rows
        ]

    def to_json(self) -> JsonObject:
        return {
            "n_runs": self.n_runs,
            "n_converged": self.n_converged,
            "parameters": {
                p.name: {
                    "predicted_std": p.predicted_std,
                    "empirical_std": p.empirical_std,
                    "rmse": p.rmse,
                    "ratio": p.ratio,
                }
                for p in self.parameters()
            },
            "units": "deg for offsets and rotations, mm for translations",
        }


def monte_carlo(
    problem: IdentificationProblem,
    n_runs: int,
    x_true: npt.ArrayLike | None = None,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> MonteCarlo:
    """Simulate ``n_runs`` sessions of ``problem``'s poses and calibrate each with ``lm``."""
    x_true = problem.zero() if x_true is None else np.asarray(x_true, dtype=float)
    design = problem.replace(T_world_tool_measured=None)
    ident = analyse_identifiability(design, x_true)
    info = design_information(design, x_true, ident)
    est = info.estimated
    C = info.covariance()
    if C is None:
        raise ArgumentError(
            "problem", "its poses determine no covariance (the information matrix is singular)"
        )
    predicted = np.sqrt(np.diag(C))
    T_true = design.predict(x_true)
    rng = np.random.default_rng(seed)
    N = problem.n_poses
    estimates, converged = [], 0
    for run in range(n_runs):
        y = np.concatenate([rng.normal(size=(N, 3)), rng.normal(size=(N, 3))], axis=1)  # position, then rotation
        T = problem.noise.perturb(T_true, y)  # the residuals' convention (NoiseModel.perturb)
        result = solve_lm(design.replace(T_world_tool_measured=T), ident)
        converged += int(result.converged)
        estimates.append(result.x[est])
        if progress is not None:
            progress(run + 1, n_runs)
    E = np.array(estimates)
    reg = problem.parameters
    return MonteCarlo(
        names=tuple(reg[i].name for i in est),
        predicted_std=predicted,
        empirical_std=E.std(axis=0, ddof=1),
        rmse=np.sqrt(np.mean((E - x_true[est]) ** 2, axis=0)),
        n_runs=n_runs,
        n_converged=converged,
        to_display=np.array([reg[i].to_display for i in est]),
    )
