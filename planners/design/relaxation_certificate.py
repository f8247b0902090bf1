"""The D-optimal relaxation's algebra: ``M(w) = F0 + Σ w_i F_i``, its gradient, and the duality-gap certificate.

For weights w on the candidates (``0 <= w <= 1``, ``Σ w = k``) and ``M(w) ≻ 0``,
``f(w) = log det M(w)`` is concave with ``∇f_i = trace(M(w)⁻¹ F_i)``, so ``f(w) + (sum of
the k largest ∇f_i) - ∇f·w`` bounds f over the whole feasible set
(:mod:`optcal.planners.design.design_bound`). Shapes: blocks A (N, r, m), ``F_i = A_iᵀ A_i``.
"""

from __future__ import annotations

import numpy as np

from optcal.errors import SolverError
from optcal.planners.design.information_updates import chunks
from optcal.planners.design.triangular_solve import lower_inverse

__all__ = [
    "certificate",
    "information_factor",
    "inverse_factor",
    "project_capped_simplex",
    "relaxation_gradient",
    "top_k_sum",
    "weighted_gram",
]


def weighted_gram(A: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``Σ w_i A_iᵀ A_i`` (m, m), chunked over candidates."""
    _, r, m = A.shape
    out = np.zeros((m, m))
    nz = np.flatnonzero(w)
    for sl in chunks(nz.size, 2 * r * m):
        idx = nz[sl]
        flat = A[idx].reshape(-1, m)
        out += flat.T @ (flat * np.repeat(w[idx], r)[:, None])
    return 0.5 * (out + out.T)


def relaxation_gradient(A: np.ndarray, Linv: np.ndarray) -> np.ndarray:
    """``∇f_i = trace(M⁻¹ F_i) = ‖A_i L⁻ᵀ‖²`` (N,) with ``M = L Lᵀ``, chunked."""
    N, r, m = A.shape
    g = np.empty(N)
    for sl in chunks(N, 2 * r * m):
        W = A[sl].reshape(-1, m) @ Linv.T
        g[sl] = np.einsum("ij,ij->i", W, W).reshape(-1, r).sum(axis=1)
    return g


def _cholesky(M: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.cholesky(M)
    except np.linalg.LinAlgError as err:
        raise SolverError("relaxed information matrix M(w) is not positive definite") from err


def inverse_factor(M: np.ndarray) -> np.ndarray:
    """``L⁻¹`` of :func:`information_factor` alone (no log det)."""
    return lower_inverse(_cholesky(M))


def information_factor(M: np.ndarray) -> tuple[np.ndarray, float]:
    """``L⁻¹`` and ``log det M`` for a PD M (whitened, so plain Cholesky is well conditioned)."""
    L = _cholesky(M)
    return lower_inverse(L), 2.0 * float(np.log(np.diag(L)).sum())


def top_k_sum(g: np.ndarray, k: int) -> float:
    return float(np.partition(g, g.size - k)[g.size - k :].sum())


def certificate(A: np.ndarray, F0: np.ndarray, w: np.ndarray, k: int) -> tuple[float, float, np.ndarray]:
    """``f(w)``, the gap ``Σ top-k ∇f - ∇f·w`` (>= 0 when w is feasible) and ∇f (N,)."""
    Linv, f = information_factor(F0 + weighted_gram(A, w))
    g = relaxation_gradient(A, Linv)
    return f, max(0.0, top_k_sum(g, k) - float(g @ w)), g


def project_capped_simplex(v: np.ndarray, k: int) -> np.ndarray:
    """Euclidean projection of v onto ``{0 <= w <= 1, Σ w = k}`` (bisection on the shift)."""
    lo, hi = float(v.min()) - 1.0, float(v.max())
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.clip(v - mid, 0.0, 1.0).sum() > k:
            lo = mid
        else:
            hi = mid
    w = np.clip(v - 0.5 * (lo + hi), 0.0, 1.0)
    return w * (k / w.sum())  # a relative 1e-15 fix-up of the sum; the certificate needs no exactness
