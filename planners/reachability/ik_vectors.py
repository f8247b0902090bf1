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
    "ATAN_APPROX_TOL",
    "BLAS_ONE_THREAD",
    "EDGE_TOL",
    "TWO_PI",
    "abs_atan2_approx",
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


# Abramowitz & Stegun 4.4.47: atan t = t (a1 + a3 t^2 + ... + a9 t^8) on [0, 1], error <= 1e-5
_ATAN_POLY = (0.9998660, -0.3302995, 0.1801410, -0.0851330, 0.0208351)
ATAN_APPROX_TOL = 1e-4  # rad: the polynomial's 1.15e-5 and float32 rounding (~1e-6), with room to spare


def abs_atan2_approx(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``|atan2(y, x)|`` (...) within :data:`ATAN_APPROX_TOL`, in the inputs' dtype, without libm.

    Arithmetic only (numpy's float32 ``arctan2`` is a scalar libm call, ~30 ns an element here):
    for bounds, never for a value kept. NaN where both are 0 (the sign of a zero ``x`` decides
    ``atan2``) or either is NaN.
    """
    ay, ax = np.abs(y), np.abs(x)
    hi = np.maximum(ay, ax)
    t = np.minimum(ay, ax)
    with np.errstate(invalid="ignore", divide="ignore"):
        np.divide(t, hi, out=t)
    t2 = t * t
    a1, a3, a5, a7, a9 = _ATAN_POLY
    p = t2 * a9
    for a in (a7, a5, a3):
        p += a
        p *= t2
    p += a1
    p *= t
    # the octant (ay > ax: pi/2 - p) and the half-plane (x < 0: pi - p) as c - sign * (c - p), the
    # sign flipped by its bit, not by masks (mispredicted: 25x slower) or np.copysign (4x slower)
    np.subtract(np.pi / 4, p, out=p)
    _times_sign(p, ax - ay)
    p += np.pi / 4  # pi/2 - (pi/4 - sign (pi/4 - p))
    _times_sign(p, x)
    return np.subtract(np.pi / 2, p, out=p)


_SIGN_BITS = {size: (np.dtype(f"i{size}"), np.iinfo(f"i{size}").min) for size in (2, 4, 8)}


def _times_sign(v: np.ndarray, s: np.ndarray) -> None:
    """``v *= sign(s)`` in place (-0.0 counts as negative): an exact flip of the sign bits."""
    ints, sign_bit = _SIGN_BITS[v.dtype.itemsize]
    bit = np.bitwise_and(np.ascontiguousarray(s, dtype=v.dtype).view(ints), sign_bit)
    np.bitwise_xor(v.view(ints), bit, out=v.view(ints))
