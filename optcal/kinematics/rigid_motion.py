"""Rotation vectors and small rigid motions (SO(3) / SE(3) helpers), batched.

The error of a frame is ``E(rho, phi) = [[Exp(phi), rho], [0, 1]]``: a
translation ``rho`` [m] and a rotation vector ``phi`` [rad], both along the
frame's own axes, right-multiplied onto the nominal frame (DOMAIN.md).

Twists are ordered ``[v; omega]`` (linear first, as pinocchio does). All
functions accept a leading batch shape ``(...)``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "adjoint_inverse",
    "exp_so3",
    "frame_error",
    "inverse_transform",
    "log_so3",
    "matmul3",
    "project_so3",
    "right_jacobian_inv_so3",
    "right_jacobian_so3",
    "rotate",
    "skew",
]

_SMALL = 1e-6


def matmul3(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` for (stacks of) 3 x 3 matrices, as three broadcast products: a batched
    matmul or einsum of 3 x 3 blocks is several times slower in numpy."""
    out = A[..., :, 0, None] * B[..., None, 0, :]
    out += A[..., :, 1, None] * B[..., None, 1, :]
    out += A[..., :, 2, None] * B[..., None, 2, :]
    return out


def rotate(R: np.ndarray, v: np.ndarray, nonzero: np.ndarray | None = None) -> np.ndarray:
    """``R @ v`` (..., 3) for matrices (..., 3, 3) and one vector (3,), as a sum of the columns
    ``v`` weights (its zero entries cost nothing; a batched matrix-vector product is slower);
    ``nonzero``: ``np.flatnonzero(v)`` when the caller knows it already."""
    nz = np.flatnonzero(v) if nonzero is None else nonzero
    if nz.size == 0:
        return np.zeros(R.shape[:-1])
    out = R[..., nz[0]] * v[nz[0]]
    for i in nz[1:]:
        out += R[..., i] * v[i]
    return out


def skew(v: npt.ArrayLike) -> np.ndarray:
    """Skew-symmetric matrices ``[v]x`` (..., 3, 3) of vectors (..., 3)."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1] = -v[..., 2]
    S[..., 0, 2] = v[..., 1]
    S[..., 1, 0] = v[..., 2]
    S[..., 1, 2] = -v[..., 0]
    S[..., 2, 0] = -v[..., 1]
    S[..., 2, 1] = v[..., 0]
    return S


def exp_so3(phi: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) [rad] (Rodrigues)."""
    phi = np.asarray(phi, dtype=float)
    theta2, small, safe = _coefficients(phi)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    K = skew(phi)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def log_so3(R: npt.ArrayLike) -> np.ndarray:
    """Rotation vectors (..., 3) [rad] of rotation matrices (..., 3, 3).

    Closed form from the trace and the skew part; rotations within 0.1 rad
    of pi (where that form loses digits) take the axis from the symmetric
    part ``(R + R^T)/2 - cos(theta) I = (1 - cos(theta)) a a^T`` instead.
    """
    R = np.asarray(R, dtype=float)
    w = 0.5 * np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1
    )
    cos = np.clip(0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0), -1.0, 1.0)
    sin = np.linalg.norm(w, axis=-1)
    theta = np.arctan2(sin, cos)
    small = theta < 1e-4
    factor = np.where(small, 1.0 + theta**2 / 6.0, theta / np.where(small, 1.0, sin))
    phi = w * factor[..., None]
    near_pi = cos < np.cos(np.pi - 0.1)
    if np.any(near_pi):
        Rn, th, wn = R[near_pi], theta[near_pi], w[near_pi]
        S = 0.5 * (Rn + np.swapaxes(Rn, -1, -2)) - cos[near_pi][..., None, None] * np.eye(3)
        S = S / (1.0 - cos[near_pi])[..., None, None]  # = a a^T
        k = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
        a = np.take_along_axis(S, k[..., None, None], axis=-1)[..., 0]
        a = a / np.linalg.norm(a, axis=-1, keepdims=True)
        sign = np.where(np.sum(a * wn, axis=-1) < 0, -1.0, 1.0)  # w = sin(theta) a picks the sign
        phi[near_pi] = a * (sign * th)[..., None]
    return phi


def _coefficients(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(theta^2, small, safe theta)`` of rotation vectors, for series near zero."""
    theta2 = np.sum(phi * phi, axis=-1)
    theta = np.sqrt(theta2)
    small = theta < _SMALL
    return theta2, small, np.where(small, 1.0, theta)


def right_jacobian_so3(phi: npt.ArrayLike) -> np.ndarray:
    """Right Jacobian ``Jr(phi)`` with ``Exp(phi + d) ≈ Exp(phi) Exp(Jr(phi) d)``."""
    phi = np.asarray(phi, dtype=float)
    theta2, small, safe = _coefficients(phi)
    a = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (safe - np.sin(safe)) / safe**3)
    K = skew(phi)
    return np.eye(3) - a[..., None, None] * K + b[..., None, None] * (K @ K)


def right_jacobian_inv_so3(phi: npt.ArrayLike) -> np.ndarray:
    """Inverse right Jacobian: ``Log(Exp(phi) Exp(w)) ≈ phi + Jr^-1(phi) w``."""
    phi = np.asarray(phi, dtype=float)
    theta2, small, safe = _coefficients(phi)
    c = np.where(
        small,
        1.0 / 12.0 + theta2 / 720.0,
        1.0 / safe**2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.sin(safe)),
    )
    K = skew(phi)
    return np.eye(3) + 0.5 * K + c[..., None, None] * (K @ K)


def project_so3(M: npt.ArrayLike) -> np.ndarray:
    """The rotation nearest to a 3x3 matrix (Frobenius norm; SVD, determinant +1)."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    return U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt


def frame_error(rho_m: npt.ArrayLike, phi_rad: npt.ArrayLike) -> np.ndarray:
    """The 4x4 error ``E(rho, phi) = [[Exp(phi), rho], [0, 1]]``."""
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.asarray(phi_rad, dtype=float))
    T[:3, 3] = rho_m
    return T


def inverse_transform(T: npt.ArrayLike) -> np.ndarray:
    """Inverses of homogeneous transforms (..., 4, 4)."""
    T = np.asarray(T, dtype=float)
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = R_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", R_t, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def adjoint_inverse(T: npt.ArrayLike) -> np.ndarray:
    """``Ad(T^-1)`` (..., 6, 6): maps a twist in frame A to frame B for ``T = T_A_B``.

    For twists ``[v; w]``: ``Ad(T^-1) = [[R^T, -R^T [p]x], [0, R^T]]``.
    """
    T = np.asarray(T, dtype=float)
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros(T.shape[:-2] + (6, 6))
    out[..., :3, :3] = R_t
    out[..., :3, 3:] = -R_t @ skew(T[..., :3, 3])
    out[..., 3:, 3:] = R_t
    return out
