"""Lab-ready order: consecutive poses close in joint space, from a start configuration.

Nearest-neighbour tour from the start, improved by 2-opt moves on the open
path (the session does not return home); the first pose stays the one
nearest to the start. Distances are the largest joint
motion between two poses [rad] (the slowest joint sets the travel time).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["path_length", "travel_order"]


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a - b).max(axis=-1)


def path_length(q_rad: np.ndarray, start_rad: np.ndarray) -> float:
    """Total travel [rad] of the path start -> q[0] -> q[1] -> … (max-joint metric)."""
    pts = np.vstack([start_rad[None], q_rad])
    return float(_dist(pts[1:], pts[:-1]).sum())


def travel_order(q_rad: npt.ArrayLike, start_rad: npt.ArrayLike, max_passes: int = 50) -> np.ndarray:
    """Permutation (k,) of the poses ``q_rad`` (k, n) for a short open path from ``start_rad`` (n,)."""
    q = np.asarray(q_rad, dtype=float)
    start = np.asarray(start_rad, dtype=float)
    k = q.shape[0]
    if k <= 1:
        return np.arange(k)
    left = list(range(k))
    visited: list[int] = []
    here = start
    while left:
        d = _dist(q[left], here)
        j = left.pop(int(np.argmin(d)))
        visited.append(j)
        here = q[j]
    order = np.array(visited)
    pts = np.vstack([start[None], q])  # index 0 = start, pose i at i + 1
    path = np.concatenate([[0], order + 1])
    D = _dist(pts[:, None, :], pts[None, :, :])
    for _ in range(max_passes):
        improved = False
        for i in range(2, len(path) - 1):  # the first pose stays the one nearest the start
            a, b = path[i - 1], path[i]
            # reverse path[i:j+1]; the last edge may be open (j = end)
            c, dd = path[i:], np.append(path[i + 1 :], -1)
            gain = D[a, b] - D[a, c]
            closing = np.where(dd >= 0, D[c, np.maximum(dd, 0)] - D[b, np.maximum(dd, 0)], 0.0)
            delta = gain + closing
            j = int(np.argmax(delta))
            if delta[j] > 1e-12:
                path[i : i + j + 1] = path[i : i + j + 1][::-1]
                improved = True
        if not improved:
            break
    return path[1:] - 1
