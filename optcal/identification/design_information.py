"""The information a set of poses carries about the determined parameters (a design).

Planning, scoring and the size sweep all ask the same questions of one
identification problem: the noise-weighted Jacobian block of every pose on
the parameters the data (and priors) determine, the prior rows, and from a
subset of poses the information matrix ``F = F0 + Σ_i B_iᵀ B_i``, its log det,
the predicted covariance ``F⁻¹`` and the parameters' predicted stds.
:class:`DesignInformation` computes the blocks once; every question is then
a small product (no forward kinematics per design).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.identification.identifiability import Identifiability, analyse_identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.observability import ObservabilityIndices, indices_of_jacobian
from optcal.identification.stacked_qr import is_large

__all__ = ["DesignInformation", "design_information", "information_matrix", "predicted_covariance"]


def information_matrix(blocks: np.ndarray, F0: np.ndarray) -> np.ndarray:
    """``F0 + Σ_i B_iᵀ B_i`` (m, m) of noise-weighted blocks (k, r, m) and prior information F0 (m, m):
    the information matrix of a design [1/SI²], the one every planner, scorer and test computes."""
    return F0 + np.einsum("kri,krj->ij", blocks, blocks)


def predicted_covariance(F: np.ndarray) -> np.ndarray | None:
    """``F⁻¹`` (m, m) [SI²]: the predicted covariance (Cramér-Rao) of an information matrix, or None
    where F is singular (a direction nothing determines)."""
    sign, _ = np.linalg.slogdet(F)
    return np.linalg.inv(F) if sign > 0 else None


@dataclass(frozen=True)
class DesignInformation:
    """Per-pose information blocks of an identification problem at one parameter vector.

    Attributes:
        problem: the identification problem (its poses are the candidates).
        identifiability: what the problem's data and priors determine.
        x: (n,) where the blocks are evaluated (SI, registry order).
        estimated: (m,) registry indices of the determined (estimated) parameters.
        blocks: (N, r, m) noise-weighted Jacobian rows of each pose on ``estimated``
            (r = 6 full pose, 3 position only) [1/SI unit].
        prior_rows: (p, m) the prior pseudo-observations' rows on ``estimated``.
    """

    problem: IdentificationProblem
    identifiability: Identifiability
    x: np.ndarray
    estimated: np.ndarray
    blocks: np.ndarray
    prior_rows: np.ndarray

    @property
    def n_poses(self) -> int:
        return int(self.blocks.shape[0])

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the determined parameters (the blocks' columns)."""
        reg = self.problem.parameters
        return tuple(reg[i].name for i in self.estimated)

    @property
    def F0(self) -> np.ndarray:
        """(m, m) the priors' information."""
        return self.prior_rows.T @ self.prior_rows

    def _rows(self, idx: npt.ArrayLike | None) -> np.ndarray:
        idx = np.arange(self.n_poses) if idx is None else np.asarray(idx, dtype=int)
        if idx.ndim != 1 or (idx.size and (idx.min() < 0 or idx.max() >= self.n_poses)):
            raise ArgumentError("idx", f"must be pose indices in [0, {self.n_poses}), got {idx!r}")
        return idx

    def jacobian(self, idx: np.ndarray | None = None) -> np.ndarray:
        """(k r + p, m) the stacked noise-weighted Jacobian of poses ``idx`` (default all) with the prior rows."""
        idx = self._rows(idx)
        return np.vstack([self.blocks[idx].reshape(-1, self.blocks.shape[2]), self.prior_rows])

    def information(self, idx: np.ndarray | None = None) -> np.ndarray:
        """(m, m) ``F0 + Σ_{i in idx} B_iᵀ B_i`` (:func:`information_matrix`)."""
        return information_matrix(self.blocks[self._rows(idx)], self.F0)

    def log_det(self, idx: np.ndarray | None = None) -> float:
        """D criterion ``log det F`` of poses ``idx`` (-inf where singular), unscaled SI."""
        sign, value = np.linalg.slogdet(self.information(idx))
        return float(value) if sign > 0 else float("-inf")

    def covariance(self, idx: np.ndarray | None = None) -> np.ndarray | None:
        """(m, m) predicted covariance ``F⁻¹`` of poses ``idx`` (SI), or None where F is singular
        (:func:`predicted_covariance`)."""
        return predicted_covariance(self.information(idx))

    def std_table(self, C: np.ndarray | None, every_parameter: bool = False) -> dict[str, float | None]:
        """Parameter name -> 1-sigma in display units (deg, mm) from a covariance ``C`` (m, m).

        Only the determined parameters, or with ``every_parameter`` all of the
        registry's (None for those nothing determines). ``C`` None gives None everywhere.
        """
        reg = self.problem.parameters
        out: dict[str, float | None] = {p.name: None for p in reg} if every_parameter else {}
        for j, i in enumerate(self.estimated):
            out[reg[i].name] = None if C is None else float(np.sqrt(C[j, j]) * reg[i].to_display)
        return out

    def predicted_std(
        self, idx: np.ndarray | None = None, every_parameter: bool = False
    ) -> dict[str, float | None]:
        """Predicted 1-sigma [deg, mm] of the determined parameters from poses ``idx`` (see :meth:`std_table`)."""
        return self.std_table(self.covariance(idx), every_parameter)

    def observability(self, idx: np.ndarray | None = None) -> ObservabilityIndices:
        """O1-O4, D, A and the condition number of poses ``idx`` (:mod:`optcal.identification.observability`)."""
        idx = self._rows(idx)
        return indices_of_jacobian(self.jacobian(idx), self.names, int(idx.size))

    def evaluated(
        self, q_rad: npt.ArrayLike | None = None, x: npt.ArrayLike | None = None
    ) -> DesignInformation:
        """The same determined parameters' blocks at other poses ``q_rad`` and/or another estimate ``x``
        (with several sessions, poses ``q_rad`` belong to the last session)."""
        problem = self.problem
        if q_rad is not None:
            q = np.asarray(q_rad, dtype=float)
            # with several sessions, poses to come are measured in the last one (the mounting in place)
            later = np.full(q.shape[0], problem.n_sessions - 1) if problem.session_names else None
            problem = problem.replace(q_rad=q, pose_labels=None, session_index=later)
        x = self.x if x is None else np.asarray(x, dtype=float)
        blocks = problem.pose_jacobians(x)[:, :, self.estimated]
        return DesignInformation(problem, self.identifiability, x, self.estimated, blocks, self.prior_rows)


def design_information(
    problem: IdentificationProblem,
    x: npt.ArrayLike | None = None,
    identifiability: Identifiability | None = None,
) -> DesignInformation:
    """The information blocks of ``problem``'s poses at ``x`` (default nominal) on its determined parameters.

    Measurements, if the problem has any, are not used: the blocks are those of the
    poses (a design); ``identifiability`` defaults to the analysis of ``problem`` at ``x``.
    """
    x = problem.zero() if x is None else np.asarray(x, dtype=float)
    seen: dict[str, Any] = {}
    if identifiability is not None:
        ident = identifiability
    else:  # a plan's data Jacobian is its design's: the analysis's evaluation serves the blocks too (but on
        # the stacked path, which keeps no Jacobian)
        plan = problem.T_world_tool_measured is None and not is_large(problem)
        ident = analyse_identifiability(problem, x, seen if plan else None)
    est = np.flatnonzero(ident.estimated)
    design = problem.replace(T_world_tool_measured=None)
    J = seen.get("data_jacobian")
    blocks = (design.pose_jacobians(x) if J is None else J.reshape(problem.n_poses, -1, problem.n_parameters))[:, :, est]
    return DesignInformation(design, ident, x, est, blocks, design.prior_jacobian()[:, est])
