"""The paper's hand recipe: every joint at its lower or upper limit (2^n corners).

Khusainov et al. picked 64 poses "near the upper and lower limit of each
leg joint"; the 2^6 corners of the joint box shrunk by a margin are that
recipe made reproducible (the baseline optimised plans are compared with).
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError

__all__ = ["corner_poses"]


def corner_poses(lower_rad: npt.ArrayLike, upper_rad: npt.ArrayLike, margin_rad: float) -> np.ndarray:
    """All ``2^n`` corners of ``[lower + margin, upper - margin]`` (2^n, n) [rad]."""
    lo = np.asarray(lower_rad, dtype=float) + margin_rad
    hi = np.asarray(upper_rad, dtype=float) - margin_rad
    if np.any(lo > hi):
        raise ArgumentError("margin_rad", "is larger than half a joint range")
    bits = np.array(list(itertools.product((0, 1), repeat=lo.size)), dtype=float)
    return lo + bits * (hi - lo)
