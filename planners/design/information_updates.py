"""The linear algebra greedy and exchange share: chunked candidate loops, log det of stacked
``I + W Wᵀ``, the (ridge-regularised) starting information and its symmetric inverse.

Shapes as in :mod:`optcal.planners.design.design_criteria`: blocks ``A`` (N, r, m), information
``M`` (m, m) in the units of the blocks.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from optcal.errors import ArgumentError
from optcal.planners.design.design_criteria import inverse_factor

__all__ = [
    "GAIN_CHUNK_FLOATS",
    "chunks",
    "logdet_unit_spd",
    "logdet_unit_spd_last",
    "ridge_start",
    "symmetric_inverse",
]

# Candidate chunks hold about this many floats per temporary (32 MB), whatever N is.
_CHUNK_FLOATS = 1 << 22
GAIN_CHUNK_FLOATS = 1 << 18  # candidates per gain batch: its work arrays stay in cache


def chunks(n: int, floats_per_item: int, floats: int = _CHUNK_FLOATS) -> Iterator[slice]:
    """Slices covering ``range(n)``, each of about ``floats / floats_per_item`` items (at least one)."""
    step = max(1, floats // max(1, floats_per_item))
    for start in range(0, n, step):
        yield slice(start, min(n, start + step))


def ridge_start(A: np.ndarray, M: np.ndarray, k_left: int, ridge: float) -> np.ndarray:
    """M, plus ``ridge · diag(d)`` when singular; d: the diagonal expected of the final design.

    ``d = diag(M) + k_left · mean_i diag(F_i)``, so the ridge is ``ridge`` relative to each
    column's own information, whatever its unit (and whatever column scaling is asked for).
    """
    if inverse_factor(M) is not None:
        return M
    d = np.diag(M) + k_left * np.einsum("nrm,nrm->m", A, A) / A.shape[0]
    d[d <= 0] = 1.0  # a column nothing informs: every gain ignores it, any ridge will do
    return M + ridge * np.diag(d)


def logdet_unit_spd(S: np.ndarray) -> np.ndarray:
    """log det (n,) of symmetric matrices (n, r, r) with ``S ⪰ I`` (e.g. ``I + W Wᵀ``).

    Gaussian elimination without pivoting (the pivots are >= 1, so it is stable),
    vectorised over the stack with the stack axis last: ~3x faster than
    ``np.linalg.slogdet``, which factors one small matrix at a time.
    """
    return logdet_unit_spd_last(np.ascontiguousarray(S.transpose(1, 2, 0)))


def logdet_unit_spd_last(L: np.ndarray) -> np.ndarray:
    """:func:`logdet_unit_spd` of matrices stored with the stack axes last: L (r, r, ...) -> (...).

    L is overwritten (by its elimination).
    """
    r = L.shape[0]
    out = np.zeros(L.shape[2:])
    for j in range(r):
        d = L[j, j]
        out += np.log(d)
        if j < r - 1:
            L[j + 1 :, j + 1 :] -= (L[j + 1 :, j] / d)[:, None] * L[j, None, j + 1 :]
    return out


def symmetric_inverse(M: np.ndarray) -> np.ndarray:
    factor = inverse_factor(M, check=False)
    if factor is None:
        raise ArgumentError("ridge", "is too small: the information matrix is singular even with it; raise it")
    K = factor[0]
    return K @ K.T
