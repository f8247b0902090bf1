"""The log-determinant ratios of Fedorov swaps ``j -> i`` at one information matrix, in closed form.

Shapes and units as in :mod:`optcal.planners.design.design_criteria`: blocks ``A`` (N, r, m), M (m, m).
"""

from __future__ import annotations

import numpy as np

from optcal.planners.design.information_updates import (
    GAIN_CHUNK_FLOATS,
    chunks,
    logdet_unit_spd,
    symmetric_inverse,
)

__all__ = ["LOGDET_TOL", "SINGULAR_REST", "SwapScorer"]

LOGDET_TOL = 1e-9
"""A swap must raise log det by more than this (rounding of the closed form is ~1e-13)."""
SINGULAR_REST = 1e-6
"""Below this least eigenvalue of ``I - G_jj`` a swap's ratio is taken by its other, solve-based form."""


class SwapScorer:
    """Best swaps ``j -> i`` by ``log det(M - F_j + F_i) - log det M`` at one M (rank-2r closed form).

    With ``G_ab = A_a M⁻¹ A_bᵀ``, ``S_i = I + G_ii`` and ``rem_j = log det(I - G_jj)`` (the
    cost of removing j), Woodbury for ``(M - F_j)⁻¹`` gives the ratio
    ``rem_j + log det(S_i + H Hᵀ)`` with ``H = G_ij R``, ``R Rᵀ = (I - G_jj)⁻¹``. When j is
    the only pose informing some direction (``I - G_jj`` singular) the equivalent
    ``log det S_i + log det(I - G_jj + G_ijᵀ S_i⁻¹ G_ij)`` (add i, then remove j) is used.

    Exact ratios are computed best-first under two cheap upper bounds, so candidates that
    cannot beat the best found are never evaluated (the answer is that of evaluating all):
    ``M + F_i ⪯ (1 + tr G_ii) M`` bounds the removal term by ``Σ log(1 - γ/(1 + tr G_ii))``
    (γ: eigenvalues of ``G_jj``), and ``M - F_j ⪰ (1 - γ_max) M`` bounds the gain by
    ``Σ log(1 + λ/(1 - γ_max))`` (λ: eigenvalues of ``G_ii``).
    """

    def __init__(self, A: np.ndarray, allowed: np.ndarray, M: np.ndarray) -> None:
        self.A, self.allowed = A, allowed
        _, r, m = A.shape
        self.K = np.linalg.cholesky(symmetric_inverse(M))  # M⁻¹ = K Kᵀ
        self.W = np.empty((allowed.size, r, m))  # A_i K, so G_ab = W_a W_bᵀ
        self.add = np.empty(allowed.size)  # log det S_i
        for sl in chunks(allowed.size, r * (m + r), GAIN_CHUNK_FLOATS):
            self.W[sl] = (A[allowed[sl]].reshape(-1, m) @ self.K).reshape(-1, r, m)
            self.add[sl] = logdet_unit_spd(np.eye(r) + np.matmul(self.W[sl], self.W[sl].transpose(0, 2, 1)))
        self.lev = np.einsum("nrm,nrm->n", self.W, self.W)  # trace G_ii

    def _exact(self, wj: np.ndarray, Gjj: np.ndarray, sub: np.ndarray) -> np.ndarray:
        _, r, m = self.A.shape
        W = self.W[sub]
        S = np.eye(r) + np.matmul(W, W.transpose(0, 2, 1))
        rest = np.eye(len(Gjj)) - Gjj
        lam = np.linalg.eigvalsh(rest)
        if lam[0] > SINGULAR_REST:
            R = np.linalg.cholesky(np.linalg.inv(rest))
            H = (W.reshape(-1, m) @ (wj.T @ R)).reshape(-1, r, len(Gjj))
            return logdet_unit_spd(S + np.matmul(H, H.transpose(0, 2, 1))) + float(np.log(lam).sum())
        Gij = (W.reshape(-1, m) @ wj.T).reshape(-1, r, len(Gjj))
        sign, logdet = np.linalg.slogdet(rest + np.matmul(Gij.transpose(0, 2, 1), np.linalg.solve(S, Gij)))
        return np.where(sign > 0, logdet, -np.inf) + self.add[sub]

    def best(self, j: int, blocked: np.ndarray, count: int, floor: float) -> tuple[np.ndarray, np.ndarray]:
        """Up to ``count`` positions in ``allowed`` (and their ratios, best first) with ratio > floor.

        blocked: (len(allowed),) bool, candidates not to consider (those in the design).
        """
        wj = self.A[j] @ self.K
        Gjj = wj @ wj.T
        gamma = np.clip(np.linalg.eigvalsh(Gjj), 0.0, 1.0)
        with np.errstate(divide="ignore"):
            bound = self.add + np.log1p(-gamma[:, None] / (1.0 + self.lev)).sum(axis=0)
            if gamma[-1] < 1.0:
                c = 1.0 / (1.0 - gamma[-1])
                extra = np.minimum((c - 1.0) * self.lev, len(gamma) * np.log(c))
                bound = np.minimum(bound, np.log1p(-gamma).sum() + self.add + extra)
        bound += 1e-9 * (1.0 + np.abs(bound))  # rounding slack: the bound must not undercut
        bound[blocked] = -np.inf
        live = np.flatnonzero(bound > floor)
        live = live[np.argsort(-bound[live], kind="stable")]
        found_pos, found_val = np.zeros(0, dtype=np.intp), np.zeros(0)
        start, batch = 0, 256
        while start < live.size:
            sub = live[start : start + batch]
            found_pos = np.concatenate([found_pos, sub])
            found_val = np.concatenate([found_val, self._exact(wj, Gjj, sub)])
            order = np.argsort(-found_val, kind="stable")[:count]
            found_pos, found_val = found_pos[order], found_val[order]
            start, batch = start + batch, 4 * batch
            if start >= live.size or (found_val.size == count and found_val[-1] >= bound[live[start]]):
                break
        keep = found_val > floor
        return found_pos[keep], found_val[keep]
