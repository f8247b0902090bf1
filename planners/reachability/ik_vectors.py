"""The small batched vector algebra of the closed-form IK: unit vectors, rotations about a fixed axis, wrapped angles.

Shared by the spherical joint groups (:mod:`~optcal.planners.reachability.spherical_group`),
the arm (:mod:`~optcal.planners.reachability.spherical_arm_ik`) and its elbow sweep. Products
of tall stacks by a small matrix go through :func:`small_matmul`, in BLAS calls small enough
to stay on the caller's thread.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "BLAS_ONE_THREAD",
    "EDGE_TOL",
    "TWO_PI",
    "axis_rotations",
    "cross",
    "joint_margin",
    "orthonormal_frame",
    "outer_terms",
    "rodrigues",
    "small_matmul",
    "unit",
    "wrap_angle",
]

EDGE_TOL = 1e-12  # acos arguments this far beyond +-1 still count (rounding at full stretch)


TWO_PI = 2.0 * np.pi


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b)`` of broadcastable (..., 3) arrays, written out: numpy's own products and
    differences (``a1 b2 - a2 b1``, ...), without its axis handling (the IK calls it on every batch)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a[..., 1] * b[..., 2], a[..., 2] * b[..., 1], out=out[..., 0])
    np.subtract(a[..., 2] * b[..., 0], a[..., 0] * b[..., 2], out=out[..., 1])
    np.subtract(a[..., 0] * b[..., 1], a[..., 1] * b[..., 0], out=out[..., 2])
    return out


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


BLAS_ONE_THREAD = 200_000  # multiply-adds per call: OpenBLAS threads products above 262144


def small_matmul(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Rows (..., k) times a small matrix (k, m), in BLAS calls small enough to stay on this thread.

    OpenBLAS would run a tall product on its thread pool, whose threads then
    spin and take the other cores from the caller.
    """
    flat = v.reshape(-1, v.shape[-1])
    rows = max(1, BLAS_ONE_THREAD // M.size)
    if flat.shape[0] <= rows:
        return (flat @ M).reshape(*v.shape[:-1], M.shape[1])
    out = np.empty((flat.shape[0], M.shape[1]))
    for k in range(0, flat.shape[0], rows):
        np.matmul(flat[k : k + rows], M, out=out[k : k + rows])
    return out.reshape(*v.shape[:-1], M.shape[1])


def rodrigues(axis: np.ndarray, angle: npt.ArrayLike, v: np.ndarray) -> np.ndarray:
    """``Rot(axis, angle) v`` for a fixed unit axis (3,), angles (...), vectors (..., 3)."""
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    par = np.einsum("...i,i->...", v, axis)[..., None] * axis
    return par + c * (v - par) + s * cross(axis, v)


def axis_rotations(axis: np.ndarray, angle: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices (K, 3, 3) about a fixed unit axis by angles (K,)."""
    return np.swapaxes(rodrigues(axis, np.asarray(angle)[:, None], np.eye(3)[None]), 1, 2)


def orthonormal_frame(e: np.ndarray) -> np.ndarray:
    """Rows ``e, x, y``: a right-handed orthonormal basis with ``x × y = e``."""
    h = np.eye(3)[np.argmin(np.abs(e))]
    x = unit(h - (h @ e) * e)
    return np.stack([e, x, np.cross(e, x)])


def outer_terms(L: np.ndarray, R: np.ndarray, out: np.ndarray) -> None:
    """Constant, cos and sin coefficients (n, 2, 5, 3) of ``a b^T`` sums, from (X a) L and (Y b) R.

    ``L``, ``R``: (n, 1 or 2, 3, 5) entries of the three vectors of each side
    (SW direction u, psi-0 normal n, binormal b): ``u u'`` + cos (``n n' + b b'``)
    + sin (``b n' - n b'``).
    """
    np.multiply(L[:, :, 0], R[:, :, 0], out=out[..., 0])
    np.add(L[:, :, 1] * R[:, :, 1], L[:, :, 2] * R[:, :, 2], out=out[..., 1])
    np.subtract(L[:, :, 2] * R[:, :, 1], L[:, :, 1] * R[:, :, 2], out=out[..., 2])


def wrap_angle(x: np.ndarray) -> np.ndarray:
    """Angles (...) wrapped into [-pi, pi]."""
    return x - TWO_PI * np.round(x / TWO_PI)


def joint_margin(theta: np.ndarray, mid: float, half: float) -> np.ndarray:
    """Distance (...) [rad] of angles in [-pi, pi] to the limits ``mid ± half``, modulo 2 pi."""
    m = np.abs(theta if mid == 0.0 else wrap_angle(theta - mid))
    return np.subtract(half, m, out=m)
