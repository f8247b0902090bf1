"""The pool's candidates to replace one pose of a design, ranked by the log det of the design they make.

A pose that cannot stay (too close to another, infeasible on the session's branch) is swapped for the
candidate whose design, the other poses kept, has the largest ``log det``: by the determinant lemma
that is the largest ``log det(I + A_i C A_iᵀ)`` with ``C`` the inverse of the other poses' information.
Shapes as in :mod:`optcal.planners.design.design_criteria`: blocks (N, r, m), F0 (m, m).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["swap_ranking"]


def swap_ranking(blocks: np.ndarray, F0: np.ndarray, design: Sequence[int], drop: int) -> np.ndarray:
    """Pool rows by log det of the design with ``design[drop]`` replaced by each (best first)."""
    keep = [p for i, p in enumerate(design) if i != drop]
    B = blocks[keep].reshape(-1, blocks.shape[2])
    F = F0 + B.T @ B
    C = np.linalg.inv(F)
    S = np.eye(blocks.shape[1]) + blocks @ C @ np.swapaxes(blocks, 1, 2)
    gain = np.linalg.slogdet(S)[1]
    gain[list(design)] = -np.inf
    return np.argsort(-gain)
