"""Randomised rounding of the D-optimal relaxation, each rounding polished by exchange.

Greedy + exchange stops at a local optimum of log det. The relaxation's
weights ``w`` (:func:`optcal.planners.design.design_bound.d_optimal_bound`) say where the
optimum's information lives: designs of k poses drawn from the relaxation's
support with probabilities ``∝ w`` (every other round ``∝ sqrt(w)``, which
reaches local optima the sharper draw misses), each improved by the D exchange
restricted to that support (plus the incumbent design), land in other,
often better, local optima. The best of the incumbent and every rounding
is kept, so the result never scores below the incumbent.

Reproducible and independent of the pool's order: candidates are ranked by
their content (a fixed projection of their blocks), the probabilities come from
the weights rounded to 1e-3, and the random draws from ``seed``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.planners.design.design_arguments import as_blocks, as_indices, as_int, as_prior, sorted_distinct
from optcal.planners.design.design_criteria import gram
from optcal.planners.design.design_memo import remembered
from optcal.planners.design.lockstep_exchange import exchange_each

__all__ = ["round_relaxation"]

_SUPPORT_TOL = 1e-4  # weights above this are the relaxation's support
_SHARPNESS = (1.0, 0.5)  # rounds alternate p ∝ w and p ∝ sqrt(w): the flatter one reaches other optima


def _logdet(A: np.ndarray, F0: np.ndarray, design: np.ndarray) -> float:
    sign, value = np.linalg.slogdet(F0 + gram(A[design]))
    return float(value) if sign > 0 else -np.inf


def _content_order(A: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``idx`` sorted by a projection of each candidate's block on a fixed random direction."""
    flat = A[idx].reshape(idx.size, -1)
    key = flat @ np.random.default_rng(12345).standard_normal(flat.shape[1])
    return idx[np.argsort(key, kind="stable")]


@remembered  # a plan and its score share the roundings (design_memo.py)
def round_relaxation(
    blocks: np.ndarray,
    weights: npt.ArrayLike,
    design: npt.ArrayLike,
    F0: np.ndarray | None = None,
    rounds: int = 32,
    seed: int = 0,
) -> np.ndarray:
    """The best D design (k,) among ``design`` and ``rounds`` exchange-polished roundings of ``weights``.

    blocks: (N, r, m) candidate blocks; weights: (N,) relaxed weights (``Σ w = k``,
    ``0 <= w <= 1``); design: (k,) incumbent indices; F0: (m, m) prior
    information or None. Returns indices in the incumbent's order when it stays best.
    """
    A = as_blocks(blocks)
    N, _, m = A.shape
    incumbent = as_indices(design, N, "design")
    w = np.asarray(weights, dtype=float)
    if w.shape != (N,) or not np.all(np.isfinite(w)):
        raise ArgumentError("weights", f"must be a finite array of shape ({N},), got shape {w.shape}")
    rounds = as_int(rounds, "rounds", 0)
    F0 = as_prior(F0, m)
    k = incumbent.size
    allowed = _content_order(A, sorted_distinct(np.concatenate([np.flatnonzero(w > _SUPPORT_TOL), incumbent])))
    if allowed.size <= k or rounds == 0:
        return incumbent
    w_r = np.round(np.clip(w[allowed], 0.0, 1.0), 3)
    probs = []
    for alpha in _SHARPNESS:
        p = w_r**alpha + 1e-6
        probs.append(p / p.sum())
    rng = np.random.default_rng(seed)
    starts = np.array([rng.choice(allowed, size=k, replace=False, p=probs[r % len(probs)]) for r in range(rounds)])
    polished = exchange_each(A, starts, F0, allowed)  # exchange(A, start, F0, candidate_subset=allowed), together
    best, best_value = incumbent, _logdet(A, F0, incumbent)
    for candidate in polished:
        value = _logdet(A, F0, candidate)
        if value > best_value + 1e-12 * abs(best_value):
            best, best_value = candidate, value
    return best
