"""The mean of rotations and their scatter about it.

The mean is the chordal L2 mean: the rotation nearest, in the Frobenius norm,
to the arithmetic mean of the matrices, its projection onto SO(3) by the SVD
``M = U S Vᵀ``, ``R_mean = U diag(1, 1, det(U Vᵀ)) Vᵀ`` (Moakher 2002,
"Means and averaging in the group of rotations"). For rotations scattered by
noise of a few mrad it equals the geodesic mean to second order, and unlike
averaging angles it knows no gimbal lock (KUKA's B = ±90°) and no wrap at
±180°. The scatter is each rotation's deviation ``Log(R_meanᵀ R_i)``, a
rotation vector in the mean frame's axes.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.kinematics.rigid_motion import log_so3, matmul3

__all__ = ["rotation_mean"]


def rotation_mean(R: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``(R_mean (3, 3), deviation_rad (n, 3))`` of rotations ``R`` (n, 3, 3), n >= 1."""
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    mean = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return mean, log_so3(matmul3(mean.T, R))
