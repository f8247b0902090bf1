"""Unit and angle conventions at the edges, converted in one place.

Inside optcal everything is SI (m, rad, rotation matrices). Files, the CLI
and reports use mm, degrees, KUKA A/B/C and URDF roll-pitch-yaw; this module
is the only place that converts between the two.

- KUKA A, B, C (deg): ``R = Rz(A) · Ry(B) · Rx(C)`` (intrinsic Z-Y'-X'', as scipy's
  ``Rotation.from_euler("ZYX", [A, B, C], degrees=True)``; written out here so the
  core does not import scipy.spatial).
- URDF rpy (rad): ``R = Rz(yaw) · Ry(pitch) · Rx(roll)``, written ``[roll, pitch, yaw]``.
- unit quaternion ``[qw, qx, qy, qz]`` (scalar first; ``q`` and ``-q`` are one rotation):
  ``R = I + 2 qw [v]x + 2 [v]x²`` with ``v = (qx, qy, qz)``, after normalising ``q``.
- rotation vector ``[rx, ry, rz]`` (axis times angle): ``R = Exp(r)`` (Rodrigues).

A measurement file's lengths are in ``"mm"`` or ``"m"`` and its angles (joint
readings, orientation angles) in ``"deg"`` or ``"rad"``
(:data:`LENGTH_UNITS`, :data:`ANGLE_UNITS`); :func:`length_to_m`,
:func:`angle_to_rad` and :func:`orientation_to_matrix` read them,
:func:`m_to_length`, :func:`rad_to_angle` and :func:`matrix_to_orientation`
write them.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.kinematics.rigid_motion import exp_so3, log_so3

__all__ = [
    "ANGLE_UNITS",
    "LENGTH_UNITS",
    "MM_PER_M",
    "ORIENTATIONS",
    "ORIENTATION_COLUMNS",
    "angle_to_rad",
    "deg_to_rad",
    "kuka_abc_deg_to_matrix",
    "length_to_m",
    "m_to_length",
    "m_to_mm",
    "matrix_to_kuka_abc_deg",
    "matrix_to_orientation",
    "matrix_to_quaternion",
    "matrix_to_rpy_rad",
    "mm_to_m",
    "orientation_to_matrix",
    "pose_to_transform",
    "quaternion_to_matrix",
    "rad_to_angle",
    "rad_to_deg",
    "rpy_rad_to_matrix",
    "transform_from_xyz_rpy",
    "transform_to_xyz_rpy",
]

MM_PER_M = 1000.0
LENGTH_UNITS = {"mm": 1.0 / MM_PER_M, "m": 1.0}  # unit -> metres per unit
ANGLE_UNITS = {"deg": np.pi / 180.0, "rad": 1.0}  # unit -> radians per unit
ORIENTATION_COLUMNS = {  # canonical column names of each orientation format
    "kuka_abc": ("a", "b", "c"),
    "rpy": ("roll", "pitch", "yaw"),
    "quaternion": ("qw", "qx", "qy", "qz"),
    "rotvec": ("rx", "ry", "rz"),
    "none": (),
}
ORIENTATIONS = tuple(ORIENTATION_COLUMNS)


def length_to_m(value: npt.ArrayLike, unit: str) -> np.ndarray:
    """Lengths in ``unit`` (``"mm"`` or ``"m"``) to metres."""
    return np.asarray(value, dtype=float) * LENGTH_UNITS[unit]


def m_to_length(value_m: npt.ArrayLike, unit: str) -> np.ndarray:
    """Metres to lengths in ``unit``."""
    return np.asarray(value_m, dtype=float) / LENGTH_UNITS[unit]


def angle_to_rad(value: npt.ArrayLike, unit: str) -> np.ndarray:
    """Angles in ``unit`` (``"deg"`` or ``"rad"``) to radians."""
    return np.asarray(value, dtype=float) * ANGLE_UNITS[unit]


def rad_to_angle(value_rad: npt.ArrayLike, unit: str) -> np.ndarray:
    """Radians to angles in ``unit``."""
    return np.asarray(value_rad, dtype=float) / ANGLE_UNITS[unit]


def quaternion_to_matrix(q: npt.ArrayLike) -> np.ndarray:
    """Quaternions ``[qw, qx, qy, qz]`` (..., 4), normalised here, to rotations (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quaternion(R: npt.ArrayLike) -> np.ndarray:
    """Rotations (..., 3, 3) to unit quaternions ``[qw, qx, qy, qz]`` with ``qw >= 0``.

    Shepperd's method: each rotation from the largest of ``4qw², 4qx², 4qy², 4qz²``
    (never a small divisor), exact to rounding.
    """
    R = np.asarray(R, dtype=float)
    r = R.reshape(-1, 3, 3)
    tr = np.trace(r, axis1=1, axis2=2)
    four = np.stack([1 + tr, 1 + 2 * r[:, 0, 0] - tr, 1 + 2 * r[:, 1, 1] - tr, 1 + 2 * r[:, 2, 2] - tr], 1)
    a = r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]  # 4 qw (qx, qy, qz)
    b = r[:, 0, 1] + r[:, 1, 0], r[:, 0, 2] + r[:, 2, 0], r[:, 1, 2] + r[:, 2, 1]  # 4 (qxqy, qxqz, qyqz)
    rows = np.stack(
        [
            np.stack([four[:, 0], a[0], a[1], a[2]], 1),
            np.stack([a[0], four[:, 1], b[0], b[1]], 1),
            np.stack([a[1], b[0], four[:, 2], b[2]], 1),
            np.stack([a[2], b[1], b[2], four[:, 3]], 1),
        ],
        1,
    )  # rows[n, k] = 4 q_k q (up to rounding)
    q = rows[np.arange(r.shape[0]), np.argmax(four, axis=1)]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(R.shape[:-2] + (4,))


def orientation_to_matrix(values: npt.ArrayLike, orientation: str, angle_unit: str = "deg") -> np.ndarray:
    """Orientation columns (..., 3 or 4) in ``orientation``'s format to rotations (..., 3, 3).

    ``angle_unit`` applies to the angles of ``kuka_abc``, ``rpy`` and ``rotvec``.
    """
    v = np.asarray(values, dtype=float)
    if orientation == "quaternion":
        return quaternion_to_matrix(v)
    a = angle_to_rad(v, angle_unit)
    if orientation == "kuka_abc":
        return _zyx_to_matrix(a[..., 0], a[..., 1], a[..., 2])
    if orientation == "rpy":
        return _zyx_to_matrix(a[..., 2], a[..., 1], a[..., 0])
    if orientation == "rotvec":
        return exp_so3(a)
    raise ValueError(f"unknown orientation format '{orientation}'; valid: {', '.join(ORIENTATIONS)}")


def matrix_to_orientation(R: npt.ArrayLike, orientation: str, angle_unit: str = "deg") -> np.ndarray:
    """Rotations (..., 3, 3) to orientation columns in ``orientation``'s format."""
    R = np.asarray(R, dtype=float)
    if orientation == "quaternion":
        return matrix_to_quaternion(R)
    if orientation == "kuka_abc":
        return rad_to_angle(_matrix_to_zyx(R), angle_unit)
    if orientation == "rpy":
        return rad_to_angle(_matrix_to_zyx(R)[..., ::-1], angle_unit)
    if orientation == "rotvec":
        return rad_to_angle(log_so3(R), angle_unit)
    raise ValueError(f"unknown orientation format '{orientation}'; valid: {', '.join(ORIENTATIONS)}")


def deg_to_rad(value_deg: npt.ArrayLike) -> np.ndarray:
    """Degrees to radians (array-like in, ndarray out)."""
    return np.deg2rad(np.asarray(value_deg, dtype=float))


def rad_to_deg(value_rad: npt.ArrayLike) -> np.ndarray:
    """Radians to degrees (array-like in, ndarray out)."""
    return np.rad2deg(np.asarray(value_rad, dtype=float))


def mm_to_m(value_mm: npt.ArrayLike) -> np.ndarray:
    """Millimetres to metres."""
    return np.asarray(value_mm, dtype=float) / MM_PER_M


def m_to_mm(value_m: npt.ArrayLike) -> np.ndarray:
    """Metres to millimetres."""
    return np.asarray(value_m, dtype=float) * MM_PER_M


def _zyx_to_matrix(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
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


def kuka_abc_deg_to_matrix(abc_deg: npt.ArrayLike) -> np.ndarray:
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


def matrix_to_kuka_abc_deg(R: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to KUKA A, B, C in degrees (..., 3)."""
    return np.rad2deg(_matrix_to_zyx(np.asarray(R, dtype=float)))


def rpy_rad_to_matrix(rpy_rad: npt.ArrayLike) -> np.ndarray:
    """URDF ``[roll, pitch, yaw]`` in rad, shape (..., 3), to rotation matrices."""
    rpy = np.asarray(rpy_rad, dtype=float)
    return _zyx_to_matrix(rpy[..., 2], rpy[..., 1], rpy[..., 0])


def matrix_to_rpy_rad(R: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to URDF ``[roll, pitch, yaw]`` in rad."""
    return _matrix_to_zyx(np.asarray(R, dtype=float))[..., ::-1]


def pose_to_transform(p_m: npt.ArrayLike, R: npt.ArrayLike) -> np.ndarray:
    """Positions (..., 3) in m and rotations (..., 3, 3) to homogeneous (..., 4, 4)."""
    p_m = np.asarray(p_m, dtype=float)
    R = np.asarray(R, dtype=float)
    T = np.zeros(p_m.shape[:-1] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p_m
    T[..., 3, 3] = 1.0
    return T


def transform_from_xyz_rpy(xyz_m: npt.ArrayLike, rpy_rad: npt.ArrayLike) -> np.ndarray:
    """A URDF-style origin (xyz in m, rpy in rad) to a 4x4 transform."""
    return pose_to_transform(np.asarray(xyz_m, dtype=float), rpy_rad_to_matrix(rpy_rad))


def transform_to_xyz_rpy(T: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """A 4x4 transform to URDF-style (xyz in m, rpy in rad)."""
    T = np.asarray(T, dtype=float)
    return T[:3, 3].copy(), matrix_to_rpy_rad(T[:3, :3])
