"""The mean of rotations and their scatter about it.

The mean is the chordal L2 mean (the rotation nearest the arithmetic mean of
the matrices; scipy's ``Rotation.mean``, by the quaternions' eigenvector): for
rotations scattered by noise of a few mrad it equals the geodesic mean to
second order, and unlike averaging angles it knows no gimbal lock (KUKA's
B = ±90°) and no wrap at ±180°. The scatter is each rotation's deviation
``Log(R_meanᵀ R_i)``, a rotation vector in the mean frame's axes.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from optcal.kinematics.rigid_motion import log_so3

__all__ = ["rotation_mean"]


def rotation_mean(R) -> tuple[np.ndarray, np.ndarray]:
    """``(R_mean (3, 3), deviation_rad (n, 3))`` of rotations ``R`` (n, 3, 3), n >= 1."""
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    mean = Rotation.from_matrix(R).mean().as_matrix()
    return mean, log_so3(mean.T[None] @ R)
