"""The similarity transform that best maps one point set onto another: scale, rotation, translation (Umeyama).

For points ``P`` (N, 3) and ``Q`` (N, 3), the least-squares ``Q ≈ s R P + t``
with ``R`` a rotation and ``s > 0`` is closed-form (Umeyama 1991): with the
centred sets ``P0``, ``Q0`` and the SVD ``Q0ᵀ P0 / N = U D Vᵀ``,
``R = U S Vᵀ`` (``S`` flips the last axis when ``det(U Vᵀ) < 0``) and
``s = trace(D S) / var(P)``. The scale answers "in which unit are these
points?" even where the model fits badly: a kinematic model a few mm off
scales a metre-wide cloud by 1 ± 0.01, while a unit mistake scales it by 1000.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError

__all__ = ["SimilarityFit", "similarity_fit"]


class SimilarityFit(NamedTuple):
    """``Q ≈ scale · R @ P + t``.

    Attributes:
        scale: s > 0 [1]; R: (3, 3) rotation; t: (3,) translation (Q's units).
        rms: rms distance of the fitted points to ``Q`` (Q's units).
        spread_p, spread_q: rms distance of each set's points to its centroid (their own units).
    """

    scale: float
    R: np.ndarray
    t: np.ndarray
    rms: float
    spread_p: float
    spread_q: float


def similarity_fit(P: npt.ArrayLike, Q: npt.ArrayLike) -> SimilarityFit:
    """The least-squares similarity ``Q ≈ s R P + t`` of two (N, 3) point sets (see the module docstring).

    Raises :class:`~optcal.errors.ArgumentError` for mismatched shapes, fewer than 3 points,
    non-finite values, or a ``P`` with no spread (all points equal).
    """
    P, Q = np.asarray(P, dtype=float), np.asarray(Q, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape != Q.shape:
        raise ArgumentError("P", f"and Q must both be (N, 3) point sets, got {P.shape} and {Q.shape}")
    if P.shape[0] < 3 or not (np.all(np.isfinite(P)) and np.all(np.isfinite(Q))):
        raise ArgumentError("P", f"and Q need at least 3 finite points each, got {P.shape[0]}")
    P0, Q0 = P - P.mean(axis=0), Q - Q.mean(axis=0)
    var_p = float(np.mean(np.sum(P0**2, axis=1)))
    if var_p <= 0.0:
        raise ArgumentError("P", "has no spread (all points equal): no scale can be fitted")
    U, D, Vt = np.linalg.svd(Q0.T @ P0 / P.shape[0])
    S = np.ones(3)
    if np.linalg.det(U @ Vt) < 0:
        S[-1] = -1.0
    R = U @ np.diag(S) @ Vt
    s = float(np.sum(D * S) / var_p)
    t = Q.mean(axis=0) - s * R @ P.mean(axis=0)
    fitted = s * P @ R.T + t
    rms = float(np.sqrt(np.mean(np.sum((fitted - Q) ** 2, axis=1))))
    return SimilarityFit(s, R, t, rms, float(np.sqrt(var_p)), float(np.sqrt(np.mean(np.sum(Q0**2, axis=1)))))
