"""Many D exchanges over one candidate subset run in lockstep: the relaxation's roundings polished together.

:func:`exchange_each` is :func:`~optcal.planners.design.fedorov_exchange.exchange` (criterion D,
every position free, candidates ``allowed``) applied to each of R starting designs, the R
exchanges advanced together: each step scores the current position of every unfinished
exchange against all of ``allowed`` in one vectorised computation and swaps where the ratio
exceeds the same tolerance. No exchange depends on another, so each design takes the swaps,
in the order, that :func:`exchange` takes from its start (the ratios come from another order
of floating-point operations, equal to ~1e-13: a pick could differ only between candidates
whose ratios tie to that precision).

The ratio of swapping the design's pose j for candidate i at M (Woodbury, as in
:class:`~optcal.planners.design.swap_ratios.SwapScorer`): ``log det(I - G_jj) + log det(S_i + H Hᵀ)``
with ``G_ab = A_a M⁻¹ A_bᵀ``, ``S_i = I + G_ii``, ``H = A_i M⁻¹ A_jᵀ R`` and ``R Rᵀ = (I - G_jj)⁻¹``:
H of every candidate for all R exchanges is one matrix product. When j alone informs some
direction (``I - G_jj`` singular) that exchange's step is the scorer's own, equivalent form.

Shapes as in :mod:`optcal.planners.design.design_criteria`: blocks (N, r, m), F0 (m, m).
"""

from __future__ import annotations

import numpy as np

from optcal.planners.design.design_criteria import design_value, gram
from optcal.planners.design.information_updates import logdet_unit_spd_last, ridge_start, symmetric_inverse
from optcal.planners.design.swap_ratios import LOGDET_TOL, SINGULAR_REST, SwapScorer

__all__ = ["exchange_each"]



def exchange_each(
    A: np.ndarray, starts: np.ndarray, F0: np.ndarray, allowed: np.ndarray, max_sweeps: int = 50, ridge: float = 1e-9
) -> np.ndarray:
    """``exchange(A, start, F0, candidate_subset=allowed)`` for each row of ``starts`` (R, k): (R, k).

    A: (N, r, m) validated blocks; starts: distinct indices per row; F0: (m, m) prior
    information; allowed: (n,) distinct candidate indices. Each row is improved by sweeps
    over its positions until a sweep swaps nothing or ``max_sweeps`` sweeps, and kept as it
    started if the result scores lower (as :func:`exchange` does).
    """
    N, r, m = A.shape
    R, k = starts.shape
    sel = starts.copy()
    in_design = np.zeros((R, N), dtype=bool)
    in_design[np.arange(R)[:, None], sel] = True
    M = np.stack([ridge_start(A, F0 + gram(A[s]), 0, ridge) for s in sel]) if R else np.zeros((0, m, m))
    flat = A[allowed].reshape(-1, m)
    Minv, S = np.empty((R, m, m)), np.empty((r, r, R, allowed.size))
    stale = np.ones(R, dtype=bool)
    at, sweep = np.zeros(R, dtype=np.intp), np.zeros(R, dtype=np.intp)
    improved = np.zeros(R, dtype=bool)
    running = np.full(R, k > 0 and max_sweeps > 0)
    while running.any():
        x = np.flatnonzero(running & stale)
        if x.size:
            Minv[x], S[:, :, x] = _information_terms(flat, A[allowed], M[x])
            stale[x] = False
        x = np.flatnonzero(running)
        js = sel[x, at[x]]
        picks = _best_swaps(A, flat, Minv[x], S[:, :, x], js, in_design[x][:, allowed])
        for t in np.flatnonzero(picks == -2):  # j alone informs a direction: the scorer's own form
            pos, _ = SwapScorer(A, allowed, M[x[t]]).best(int(js[t]), in_design[x[t], allowed], 1, LOGDET_TOL)
            picks[t] = pos[0] if pos.size else -1
        for t in np.flatnonzero(picks >= 0):
            e, i, j = x[t], int(allowed[picks[t]]), int(js[t])
            M[e] = M[e] + A[i].T @ A[i] - A[j].T @ A[j]
            in_design[e, i], in_design[e, j] = True, False
            sel[e, at[e]] = i
            stale[e] = improved[e] = True
        at[x] += 1
        for e in x[at[x] == k]:  # the end of a sweep
            if improved[e] and sweep[e] + 1 < max_sweeps:
                at[e], sweep[e], improved[e] = 0, sweep[e] + 1, False
            else:
                running[e] = False
    for e in range(R):
        if _logdet(A, F0, sel[e]) < _logdet(A, F0, starts[e]):
            sel[e] = starts[e]
    return sel


def _logdet(A: np.ndarray, F0: np.ndarray, design: np.ndarray) -> float:
    return design_value(F0 + gram(A[design]), "D", len(design), None, None, "max")


def _information_terms(flat: np.ndarray, Aal: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(M⁻¹ (X, m, m), S (r, r, X, n))`` of X information matrices M (X, m, m): S_i = I + A_i M⁻¹ A_iᵀ."""
    X, m, _ = M.shape
    n, r, _ = Aal.shape
    d = np.sqrt(np.einsum("xii->xi", M))
    scale = d[:, :, None] * d[:, None, :]
    try:
        Linv = np.linalg.inv(np.linalg.cholesky(M / scale))  # Jacobi-scaled, as symmetric_inverse
    except np.linalg.LinAlgError:
        for Mx in M:
            symmetric_inverse(Mx)  # raises the scorer's error for the singular one
        raise
    Minv = np.matmul(Linv.transpose(0, 2, 1), Linv) / scale
    Minv = 0.5 * (Minv + Minv.transpose(0, 2, 1))
    Y = (flat @ Minv.transpose(1, 0, 2).reshape(m, X * m)).reshape(n, r, X, m)
    G = np.matmul(Y.transpose(2, 0, 1, 3), Aal.transpose(0, 2, 1)[None])  # (X, n, r, r)
    S = np.ascontiguousarray(G.transpose(2, 3, 0, 1))
    S[np.arange(r), np.arange(r)] += 1.0
    return Minv, S


def _best_swaps(
    A: np.ndarray, flat: np.ndarray, Minv: np.ndarray, S: np.ndarray, js: np.ndarray, blocked: np.ndarray
) -> np.ndarray:
    """Per exchange (X,): the position in ``allowed`` of the best swap for its pose ``js``, -1 when no
    swap raises log det by more than the tolerance, -2 when ``I - G_jj`` is singular (not scored)."""
    X, m, _ = Minv.shape
    r = A.shape[1]
    n = blocked.shape[1]
    P = np.matmul(A[js], Minv)  # A_j M⁻¹ (X, r, m)
    rest = np.eye(r) - np.matmul(P, A[js].transpose(0, 2, 1))
    lam = np.linalg.eigvalsh(rest)
    regular = lam[:, 0] > SINGULAR_REST
    out = np.full(X, -2, dtype=np.intp)
    rows = np.flatnonzero(regular)
    if not rows.size:
        return out
    U = np.matmul(P[rows].transpose(0, 2, 1), np.linalg.cholesky(np.linalg.inv(rest[rows])))  # M⁻¹ A_jᵀ R
    H = (flat @ U.transpose(1, 0, 2).reshape(m, -1)).reshape(n, r, rows.size, r)
    H = np.ascontiguousarray(H.transpose(1, 3, 2, 0))  # (a, c, X', n)
    T = S[:, :, rows].copy()
    for c in range(r):
        T += H[:, c][:, None] * H[:, c][None, :]
    ratio = logdet_unit_spd_last(T) + np.log(lam[rows]).sum(axis=1)[:, None]
    ratio[blocked[rows]] = -np.inf
    best = np.argmax(ratio, axis=1)
    out[rows] = np.where(ratio[np.arange(rows.size), best] > LOGDET_TOL, best, -1)
    return out
