"""Fedorov exchange (modified, DETMAX-like) of a k-pose design: closed-form rank-2r swap ratios.

Shapes, criteria and units as in :mod:`optcal.planners.design.design_criteria`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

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
from optcal.planners.design.design_criteria import design_value, gram
from optcal.planners.design.design_memo import remembered
from optcal.planners.design.information_updates import ridge_start
from optcal.planners.design.swap_ratios import LOGDET_TOL, SwapScorer

__all__ = ["exchange"]

# A swap must raise any other criterion by more than this, relative to its magnitude.
_REL_TOL = 1e-9
# Shortlist of swap-in candidates (best by D ratio) evaluated directly for non-D criteria.
_SHORTLIST = 32


@remembered  # a plan and its score share the polished selection (design_memo.py)
def exchange(
    blocks: np.ndarray,
    selected: np.ndarray,
    F0: np.ndarray | None = None,
    criterion: str = "D",
    max_sweeps: int = 50,
    candidate_subset: npt.ArrayLike | None = None,
    forced: npt.ArrayLike = (),
    scale: npt.ArrayLike | None = None,
    test_blocks: np.ndarray | None = None,
    g_mode: str = "max",
    ridge: float = 1e-9,
    shortlist: int = _SHORTLIST,
) -> np.ndarray:
    """Fedorov exchange (modified, DETMAX-like): swap poses while the criterion improves.

    blocks: (N, r, m); selected: (k,) distinct indices, the starting design;
    returns (k,) indices, each swap replacing its pose in place. A sweep visits
    every position whose pose is not in ``forced`` (which must be in
    ``selected``) and swaps in the best candidate of ``candidate_subset``
    (indices, default the whole pool) if it improves the criterion; it stops
    after a sweep with no improving swap or ``max_sweeps`` sweeps.

    - D / O1: the closed-form log-determinant ratio of the rank-2r swap
      ``M - F_j + F_i``, for all allowed candidates at once (``ridge`` as in
      :func:`greedy` while the design is singular).
    - others: the ``shortlist`` best candidates by that D ratio are scored directly
      with :func:`criterion_value`; a singular start is first made regular by D.

    The output never scores worse than the input on ``criterion`` (checked on the
    exact matrices at the end; the input is returned otherwise).
    """
    A = as_blocks(blocks)
    N, _, m = A.shape
    sel = as_indices(selected, N, "selected")
    if sel.size == 0:
        raise ArgumentError("selected", "must hold at least one index")
    F0 = as_prior(F0, m)
    max_sweeps = as_int(max_sweeps, "max_sweeps", 0)
    shortlist = as_int(shortlist, "shortlist", 1)
    forced = as_indices(forced, N, "forced")
    if forced.size and not np.isin(forced, sel).all():  # (np.isin imports numpy.ma, ~15 ms: only where forced)
        raise ArgumentError("forced", "must be a subset of `selected`")
    allowed = (
        np.arange(N) if candidate_subset is None else as_indices(candidate_subset, N, "candidate_subset")
    )
    scale = as_scale(scale, m)
    tb = check_criterion(criterion, test_blocks, g_mode, m)
    check_ridge(ridge)

    def score(design: np.ndarray) -> float:
        return design_value(F0 + gram(A[design]), criterion, len(design), scale, tb, g_mode)

    start = score(sel)
    fixed = set(forced.tolist())
    free = [p for p in range(sel.size) if int(sel[p]) not in fixed]
    out = sel.copy()
    if criterion in ("D", "O1") or not np.isfinite(start):
        out = _exchange_logdet(A, out, free, F0, allowed, ridge, max_sweeps)
    if criterion not in ("D", "O1"):
        out = _exchange_direct(A, out, free, F0, allowed, max_sweeps, shortlist, score)
    return out if score(out) >= start else sel.copy()


_Pick = Callable[[SwapScorer, np.ndarray, int, np.ndarray], int]
"""``pick(scorer, sel, p, blocked)``: the candidate to swap in for ``sel[p]``, or -1."""


def _sweep_swaps(
    A: np.ndarray,
    sel: np.ndarray,
    free: Sequence[int],
    allowed: np.ndarray,
    max_sweeps: int,
    information: Callable[[np.ndarray], np.ndarray],
    pick: _Pick,
) -> np.ndarray:
    """Sweeps over the positions ``free`` of ``sel`` until one swaps nothing (or ``max_sweeps``).

    ``pick(scorer, sel, p, blocked)`` returns the candidate to swap in for ``sel[p]``, or -1
    (sel: the design so far; blocked: which of ``allowed`` are in it); the scorer is built at
    ``information(sel)`` (m, m) and again after every swap.
    """
    sel = sel.copy()
    in_design = np.zeros(A.shape[0], dtype=bool)
    in_design[sel] = True
    scorer = None
    for _ in range(max_sweeps):
        improved = False
        for p in free:
            if scorer is None:
                scorer = SwapScorer(A, allowed, information(sel))
            j = sel[p]
            i = pick(scorer, sel, p, in_design[allowed])
            if i >= 0:
                in_design[i], in_design[j] = True, False
                sel[p] = i
                scorer, improved = None, True
        if not improved:
            break
    return sel


def _exchange_logdet(
    A: np.ndarray,
    sel: np.ndarray,
    free: Sequence[int],
    F0: np.ndarray,
    allowed: np.ndarray,
    ridge: float,
    max_sweeps: int,
) -> np.ndarray:
    M = ridge_start(A, F0 + gram(A[sel]), 0, ridge)  # updated by each swap: the ridge stays

    def pick(scorer: SwapScorer, sel: np.ndarray, p: int, blocked: np.ndarray) -> int:
        nonlocal M
        j = sel[p]
        pos, _ = scorer.best(j, blocked, 1, LOGDET_TOL)
        if not pos.size:
            return -1
        i = int(allowed[pos[0]])
        M = M + A[i].T @ A[i] - A[j].T @ A[j]
        return i

    return _sweep_swaps(A, sel, free, allowed, max_sweeps, lambda _: M, pick)


def _exchange_direct(
    A: np.ndarray,
    sel: np.ndarray,
    free: Sequence[int],
    F0: np.ndarray,
    allowed: np.ndarray,
    max_sweeps: int,
    shortlist: int,
    score: Callable[[np.ndarray], float],
) -> np.ndarray:
    current = score(sel)
    if not np.isfinite(current):
        return sel.copy()

    def pick(scorer: SwapScorer, sel: np.ndarray, p: int, blocked: np.ndarray) -> int:
        nonlocal current
        pos, _ = scorer.best(sel[p], blocked, shortlist, -np.inf)
        best_value, best_i = current, -1
        for i in allowed[pos]:
            trial = sel.copy()
            trial[p] = i
            v = score(trial)
            if v > best_value + _REL_TOL * max(1.0, abs(best_value)):
                best_value, best_i = v, int(i)
        if best_i >= 0:
            current = best_value
        return best_i

    return _sweep_swaps(A, sel, free, allowed, max_sweeps, lambda s: F0 + gram(A[s]), pick)
