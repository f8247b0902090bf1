"""Distinct poses: any two planned poses at least ``[plan] min_separation_deg`` apart in some joint.

A D-optimal design piles its weight on the joint box's corners and faces, and
greedy selection from a dense pool can pick two candidates a fraction of a
degree apart: two measurements of nearly one pose, which a lab would count as
one. After the selection, while two poses (or a pose and a kept, already
measured one) are closer than the separation (the largest joint difference),
the one whose removal loses less log det is swapped for the pool candidate that
keeps the most log det among those far enough from every other pose (rank-one
updates). The certified bound is over all designs from the pool, so it stays
valid; the D-efficiency reports what the separation costs.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.planners.design.swap_ranking import swap_ranking

__all__ = ["closest_pair", "separate_poses"]

FloatArray = npt.NDArray[np.float64]


def _distance(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.abs(a[:, None] - b[None]).max(axis=2)


def closest_pair(q_rad: FloatArray) -> tuple[int, int, float]:
    """``(i, j, distance [rad])`` of the two poses (k, n) closest in the largest-joint-difference metric."""
    d = _distance(q_rad, q_rad)
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    return int(i), int(j), float(d[i, j])


def _log_det_without(blocks: FloatArray, F0: FloatArray, design: list[int], i: int) -> float:
    keep = [p for k, p in enumerate(design) if k != i]
    B = blocks[keep].reshape(-1, blocks.shape[2])
    sign, val = np.linalg.slogdet(F0 + B.T @ B)
    return float(val) if sign > 0 else -np.inf


def separate_poses(
    q_pool_rad: npt.ArrayLike,
    blocks: FloatArray,
    F0: FloatArray,
    picked: npt.ArrayLike,
    min_separation_rad: float,
    fixed_rad: npt.ArrayLike | None = None,
) -> tuple[npt.NDArray[np.int64], int]:
    """The design ``picked`` (k,) (pool rows) with every pair at least ``min_separation_rad`` apart,
    and from the poses ``fixed_rad`` (m, n) too (kept ones); returns ``(design (k,), swaps)``.

    A pose with no candidate far enough from the others stays (the pool is too small for the
    separation): ``swaps`` counts the replacements made.
    """
    q_pool = np.asarray(q_pool_rad, dtype=float)
    design = [int(p) for p in np.asarray(picked).reshape(-1)]
    fixed = np.zeros((0, q_pool.shape[1])) if fixed_rad is None else np.atleast_2d(np.asarray(fixed_rad, float))
    if min_separation_rad <= 0 or not design:
        return np.array(design, np.int64), 0
    swaps, stuck = 0, set[int]()
    for _ in range(2 * len(design)):
        Q = q_pool[design]
        d = _distance(Q, Q)
        np.fill_diagonal(d, np.inf)
        near = np.minimum(d.min(axis=1), _distance(Q, fixed).min(axis=1) if fixed.size else np.inf)
        bad = [int(i) for i in np.flatnonzero(near < min_separation_rad) if int(i) not in stuck]
        if not bad:
            break
        # of the poses too close to another, the one whose removal loses least
        i = max(bad, key=lambda k: _log_det_without(blocks, F0, design, k))
        others = np.vstack([np.delete(Q, i, axis=0), fixed])
        for r in swap_ranking(blocks, F0, design, i):
            if _distance(q_pool[[r]], others).min() >= min_separation_rad:
                design[i] = int(r)
                swaps += 1
                break
        else:
            stuck.add(i)
    return np.array(design, np.int64), swaps
