"""Greedy design of k measurement poses (rank-r determinant-lemma and Woodbury gains), and the
random baseline it is compared against.

Shapes, criteria and units as in :mod:`optcal.planners.design.design_criteria`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.planners.design.design_arguments import (
    as_blocks,
    as_indices,
    as_int,
    as_prior,
    as_scale,
    check_criterion,
    check_ridge,
)
from optcal.planners.design.design_criteria import gram
from optcal.planners.design.fedorov_exchange import exchange
from optcal.planners.design.information_updates import (
    GAIN_CHUNK_FLOATS,
    chunks,
    logdet_unit_spd,
    ridge_start,
    symmetric_inverse,
)

__all__ = ["greedy", "random_design"]


def _add_gains(
    A: np.ndarray, idx: np.ndarray | None, K: np.ndarray, Qhalf: np.ndarray | None = None
) -> np.ndarray:
    """Gain of adding each candidate ``idx`` (n,) (None = all): log det(I + A_i M⁻¹ A_iᵀ), M⁻¹ = K Kᵀ.

    With ``Qhalf`` (m, q), the drop of ``trace(M⁻¹ Q)``, ``Q = Qhalf Qhalfᵀ``, instead:
    ``trace(S⁻¹ A_i M⁻¹ Q M⁻¹ A_iᵀ)`` with ``S = I + A_i M⁻¹ A_iᵀ`` (Woodbury).
    """
    _, r, m = A.shape
    n = A.shape[0] if idx is None else idx.size
    gains = np.empty(n)
    if Qhalf is not None:
        MQ = K @ (K.T @ Qhalf)
    for sl in chunks(n, r * (m + r), GAIN_CHUNK_FLOATS):
        flat = (A[sl] if idx is None else A[idx[sl]]).reshape(-1, m)
        W = (flat @ K).reshape(-1, r, m)
        S = np.eye(r) + np.matmul(W, W.transpose(0, 2, 1))
        if Qhalf is None:
            gains[sl] = logdet_unit_spd(S)
        else:
            Y = (flat @ MQ).reshape(-1, r, MQ.shape[1])
            gains[sl] = np.einsum("nij,nij->n", np.linalg.solve(S, Y), Y)
    return gains


def _lazy_best(A: np.ndarray, K: np.ndarray, upper: np.ndarray, batch: int = 256) -> int:
    """Index of the best D gain, refreshing only the candidates whose stale gain could still win.

    ``upper`` (N,): gains at an earlier, smaller M (-inf = excluded), updated in place. log det
    is submodular, so a gain only falls as M grows: a stale gain bounds the fresh one (Minoux's
    lazy greedy). Candidates are refreshed best stale gain first, in doubling batches, until no
    stale gain beats the best fresh one: the pick is exactly the one a full evaluation makes
    (ties to the lower index).
    """
    fresh = ~np.isfinite(upper)  # excluded candidates are never refreshed
    best, best_gain = -1, -np.inf
    while True:
        live = np.flatnonzero((upper >= best_gain) & ~fresh)
        if live.size == 0:
            return best
        if live.size > batch:
            live = live[np.argpartition(-upper[live], batch - 1)[:batch]]
        upper[live] = _add_gains(A, live, K)
        fresh[live] = True
        for i in live[upper[live] == upper[live].max()]:
            if upper[i] > best_gain or (upper[i] == best_gain and i < best):
                best, best_gain = int(i), float(upper[i])
        batch *= 2


def _trace_weight_root(
    criterion: str, g_mode: str, scale: np.ndarray | None, tb: np.ndarray | None, m: int
) -> np.ndarray | None:
    """``Q^(1/2)`` of the trace gains (A: ``diag(scale)``, mean-G: of ``mean_t B_tᵀB_t``), None for D."""
    if criterion == "A":
        return np.diag(scale) if scale is not None else np.eye(m)
    if criterion == "G" and g_mode == "mean":
        if tb is None:
            raise ArgumentError("test_blocks", "(T, r, m) is required for criterion 'G'")
        lam, V = np.linalg.eigh(gram(tb) / len(tb))
        return V * np.sqrt(np.clip(lam, 0.0, None))
    return None


def _picks(A: np.ndarray, M: np.ndarray, picked: list[int], k: int, Qhalf: np.ndarray | None) -> list[int]:
    """``picked`` extended to k poses, one best gain at a time (lazy for the D gain), ``M⁻¹`` by Woodbury."""
    Minv = symmetric_inverse(M)
    upper = None
    while len(picked) < k:
        try:
            K = np.linalg.cholesky(Minv)
        except np.linalg.LinAlgError:  # Woodbury drift broke M⁻¹'s definiteness: restart from M
            Minv = symmetric_inverse(M)
            K = np.linalg.cholesky(Minv)
        if upper is None or Qhalf is not None:  # the trace gain is not submodular: no lazy steps
            upper = _add_gains(A, None, K, Qhalf)
            upper[picked] = -np.inf
            i = int(np.argmax(upper))
        else:
            i = _lazy_best(A, K, upper)
        Ai = A[i]
        P = Ai @ Minv
        Minv = Minv - P.T @ np.linalg.solve(np.eye(len(Ai)) + P @ Ai.T, P)
        Minv = 0.5 * (Minv + Minv.T)
        M = M + Ai.T @ Ai
        upper[i] = -np.inf
        picked.append(i)
    return picked


def greedy(
    blocks: np.ndarray,
    k: int,
    F0: np.ndarray | None = None,
    criterion: str = "D",
    forced: npt.ArrayLike = (),
    scale: npt.ArrayLike | None = None,
    test_blocks: np.ndarray | None = None,
    g_mode: str = "max",
    ridge: float = 1e-9,
) -> np.ndarray:
    """Greedy design of k poses: indices (k,) in pick order, ``forced`` first.

    blocks: (N, r, m) noise-weighted candidate blocks; k: design size, forced
    poses included (``len(forced) <= k <= N``); F0: (m, m) prior information or
    None; forced: indices always in the design (e.g. poses already measured).
    criterion, scale, test_blocks, g_mode: as in :func:`criterion_value`.

    - D (and O1, which orders designs of one size as D does): each step adds the
      candidate maximising ``log det(I_r + A_i M⁻¹ A_iᵀ)`` (rank-r determinant lemma),
      vectorised in chunks of candidates; ``M⁻¹`` follows by Woodbury. log det is
      submodular, so a gain computed at an earlier step bounds today's: after the
      first step only the candidates whose stale gain could still win are refreshed
      (lazy greedy), and the pick is exactly the one of a full evaluation.
    - A and mean-G: the exact Woodbury gain ``trace(S⁻¹ A_i M⁻¹ Q M⁻¹ A_iᵀ)`` (the
      drop of ``trace(M⁻¹ Q)``, ``S = I + A_i M⁻¹ A_iᵀ``), ``Q = diag(scale²)`` for A,
      ``mean_t B_tᵀB_t`` for G, for every candidate at every step (not submodular).
    - E, O2, O3, O4, max-G (no cheap gain): greedy on D, then :func:`exchange` on
      the requested criterion evaluated directly.

    ridge: while ``F0 + Σ_forced F_i`` is (numerically) singular, e.g. with no
    prior, M starts with ``ridge · diag(d)`` added, d the diagonal of the final
    design's M as expected from the pool (``diag(M) + (k - len(forced)) · mean_i
    diag(F_i)``), i.e. a ridge of ``ridge`` relative to each column's own
    information, whatever its unit. As ε → 0, ``log det(M + εD) = (m - rank) log ε
    + const + o(1)``: the gains first maximise the rank, then the determinant of
    the informed subspace, which is how the unregularised criterion ranks designs.
    At 1e-9 the ridge moves log det of a full-rank design by about 1e-9 times the
    sum of its Jacobi-scaled inverse's diagonal, far below the gaps between
    candidate designs. The ridge stays in M for all picks.
    """
    A = as_blocks(blocks)
    N, _, m = A.shape
    k = as_int(k, "k", 1, N)
    F0 = as_prior(F0, m)
    forced = as_indices(forced, N, "forced")
    if forced.size > k:
        raise ArgumentError("forced", f"has {forced.size} poses, more than the design size `k` = {k}")
    scale = as_scale(scale, m)
    tb = check_criterion(criterion, test_blocks, g_mode, m)
    check_ridge(ridge)

    Qhalf = _trace_weight_root(criterion, g_mode, scale, tb, m)
    M = ridge_start(A, F0 + gram(A[forced]), k - forced.size, ridge)
    picked = _picks(A, M, list(forced), k, Qhalf)
    design = np.array(picked, dtype=np.intp)
    if criterion in ("E", "O2", "O3", "O4") or (criterion == "G" and g_mode == "max"):
        design = exchange(
            A, design, F0, criterion, forced=forced, scale=scale, test_blocks=tb, g_mode=g_mode, ridge=ridge
        )
    return design


def random_design(n_candidates: int, k: int, seed: int) -> np.ndarray:
    """k distinct indices (k,) drawn uniformly from ``range(n_candidates)``, sorted (the baseline)."""
    n_candidates = as_int(n_candidates, "n_candidates", 1)
    k = as_int(k, "k", 1, n_candidates)
    seed = as_int(seed, "seed", 0)
    return np.sort(np.random.default_rng(seed).choice(n_candidates, size=k, replace=False))
