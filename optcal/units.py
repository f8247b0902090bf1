"""Unit and angle conventions at the edges, converted in one place.

Inside optcal everything is SI (m, rad, rotation matrices). Files, the CLI
and reports use mm, degrees, KUKA A/B/C and URDF roll-pitch-yaw; this module
is the only place that converts between the two.

- KUKA A, B, C (deg): ``R = Rz(A) · Ry(B) · Rx(C)`` (intrinsic Z-Y'-X'', as scipy's
  ``Rotation.from_euler("ZYX", [A, B, C], degrees=True)``; written out here so the
  core does not import scipy.spatial).
- URDF rpy (rad): ``R = Rz(yaw) · Ry(pitch) · Rx(roll)``, written ``[roll, pitch, yaw]``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "MM_PER_M",
    "deg_to_rad",
    "kuka_abc_deg_to_matrix",
    "m_to_mm",
    "matrix_to_kuka_abc_deg",
    "matrix_to_rpy_rad",
    "mm_to_m",
    "pose_to_transform",
    "rad_to_deg",
    "rpy_rad_to_matrix",
    "transform_from_xyz_rpy",
    "transform_to_xyz_rpy",
]

MM_PER_M = 1000.0


def deg_to_rad(value_deg):
    """Degrees to radians (array-like in, ndarray out)."""
    return np.deg2rad(np.asarray(value_deg, dtype=float))


def rad_to_deg(value_rad):
    """Radians to degrees (array-like in, ndarray out)."""
    return np.rad2deg(np.asarray(value_rad, dtype=float))


def mm_to_m(value_mm):
    """Millimetres to metres."""
    return np.asarray(value_mm, dtype=float) / MM_PER_M


def m_to_mm(value_m):
    """Metres to millimetres."""
    return np.asarray(value_m, dtype=float) * MM_PER_M


def _zyx_to_matrix(a, b, c) -> np.ndarray:
    """``Rz(a) Ry(b) Rx(c)`` for angle arrays [rad] of one shape (...,) -> (..., 3, 3)."""
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    R = np.empty((*np.shape(a), 3, 3))
    R[..., 0, 0] = ca * cb
    R[..., 0, 1] = ca * sb * sc - sa * cc
    R[..., 0, 2] = ca * sb * cc + sa * sc
    R[..., 1, 0] = sa * cb
    R[..., 1, 1] = sa * sb * sc + ca * cc
    R[..., 1, 2] = sa * sb * cc - ca * sc
    R[..., 2, 0] = -sb
    R[..., 2, 1] = cb * sc
    R[..., 2, 2] = cb * cc
    return R


def kuka_abc_deg_to_matrix(abc_deg) -> np.ndarray:
    """KUKA A, B, C in degrees, shape (..., 3), to rotation matrices (..., 3, 3)."""
    abc = np.deg2rad(np.asarray(abc_deg, dtype=float))
    return _zyx_to_matrix(abc[..., 0], abc[..., 1], abc[..., 2])


def _matrix_to_zyx(R: np.ndarray) -> np.ndarray:
    """Angles (..., 3) [rad] with ``R = Rz(a) Ry(b) Rx(c)``, exact to rounding even at b = ±90°.

    ``a`` comes from the first column; ``b`` and ``c`` from ``Rz(a)^T R = Ry(b) Rx(c)``,
    whose entries used here are of order one, so the three angles always
    reproduce ``R`` (near gimbal lock only a ± c is physical, and it is kept).
    """
    a = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    ca, sa = np.cos(a), np.sin(a)
    # rows of Rz(a)^T R
    r0 = ca[..., None] * R[..., 0, :] + sa[..., None] * R[..., 1, :]
    r1 = -sa[..., None] * R[..., 0, :] + ca[..., None] * R[..., 1, :]
    b = np.arctan2(-R[..., 2, 0], r0[..., 0])
    c = np.arctan2(-r1[..., 2], r1[..., 1])
    return np.stack([a, b, c], axis=-1)


def matrix_to_kuka_abc_deg(R) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to KUKA A, B, C in degrees (..., 3)."""
    return np.rad2deg(_matrix_to_zyx(np.asarray(R, dtype=float)))


def rpy_rad_to_matrix(rpy_rad) -> np.ndarray:
    """URDF ``[roll, pitch, yaw]`` in rad, shape (..., 3), to rotation matrices."""
    rpy = np.asarray(rpy_rad, dtype=float)
    return _zyx_to_matrix(rpy[..., 2], rpy[..., 1], rpy[..., 0])


def matrix_to_rpy_rad(R) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to URDF ``[roll, pitch, yaw]`` in rad."""
    return _matrix_to_zyx(np.asarray(R, dtype=float))[..., ::-1]


def pose_to_transform(p_m, R) -> np.ndarray:
    """Positions (..., 3) in m and rotations (..., 3, 3) to homogeneous (..., 4, 4)."""
    p_m = np.asarray(p_m, dtype=float)
    R = np.asarray(R, dtype=float)
    T = np.zeros(p_m.shape[:-1] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p_m
    T[..., 3, 3] = 1.0
    return T


def transform_from_xyz_rpy(xyz_m, rpy_rad) -> np.ndarray:
    """A URDF-style origin (xyz in m, rpy in rad) to a 4x4 transform."""
    return pose_to_transform(np.asarray(xyz_m, dtype=float), rpy_rad_to_matrix(rpy_rad))


def transform_to_xyz_rpy(T) -> tuple[np.ndarray, np.ndarray]:
    """A 4x4 transform to URDF-style (xyz in m, rpy in rad)."""
    T = np.asarray(T, dtype=float)
    return T[:3, 3].copy(), matrix_to_rpy_rad(T[:3, :3])
