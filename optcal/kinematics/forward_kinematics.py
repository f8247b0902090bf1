"""Batched forward kinematics and tip-frame Jacobians of a :class:`~optcal.kinematics.chain.Chain`.

Three backends compute the same thing:
- ``"numpy"`` (default): all poses at once from the chain's joint placements
  and axes (extracted from the pinocchio model);
- ``"pinocchio"``: the reference, one pinocchio call per pose;
- ``"torch"``: batched in torch float64 (:mod:`optcal.kinematics.torch_kinematics`,
  optional, imported only when asked; GPU-ready).
Tests hold them equal to 1e-12 (torch: 1e-10).

A prismatic joint translates its child frame by ``t_k`` [m] along its axis
(no rotation); its Jacobian column is ``[axis; 0]``. The torch backend
computes revolute chains only: a chain with a prismatic joint asked of it
is computed by numpy (same numbers, documented in the README).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.kinematics.chain import Chain
from optcal.kinematics.rigid_motion import matmul3, rotate, skew

__all__ = ["BACKENDS", "fastest_backend", "fk", "fk_jacobian", "joint_axes", "joint_frames", "link_frames"]

BACKENDS = ("numpy", "pinocchio", "torch")


def _cuda_device_visible() -> bool:
    """Whether an NVIDIA GPU is visible to this process, read from the driver (never imports torch)."""
    gpus = Path("/proc/driver/nvidia/gpus")
    try:
        return gpus.is_dir() and any(gpus.iterdir())
    except OSError:
        return False


def fastest_backend(n_poses: int) -> str:
    """The fastest available backend for ``n_poses`` configurations (never imports torch itself).

    numpy on a CPU: the planner's information blocks take 0.30 s (numpy) against
    1.33 s (torch, about 1 s of it its import) at 16 000 poses and 2.5 s against
    3.1 s at 100 000 on a 2-core machine (benchmarks/plan_backend.py): beyond the
    kinematics, the blocks' algebra is numpy's either way. torch (float64) from
    256 poses where it is installed and an NVIDIA GPU is visible.
    """
    import importlib.util

    if n_poses < 256 or importlib.util.find_spec("torch") is None:
        return "numpy"
    return "torch" if _cuda_device_visible() else "numpy"


def _check(chain: Chain, t_rad: npt.ArrayLike) -> np.ndarray:
    t = np.asarray(t_rad, dtype=float)
    if t.ndim != 2 or t.shape[1] != chain.n_joints:
        raise ArgumentError("t_rad", f"must have shape (N, {chain.n_joints}), got {t.shape}")
    return t


def _joint_rotations(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) about a fixed unit ``axis`` by ``angle`` (N,) [rad]."""
    s, c = np.sin(angle), np.cos(angle)
    principal = np.flatnonzero(np.abs(axis) == 1.0)
    if principal.size == 1:  # x, y or z axis (either sign): fill the four entries directly
        i = int(principal[0])
        j, k = (i + 1) % 3, (i + 2) % 3
        s = s * axis[i]
        R = np.zeros((angle.shape[0], 3, 3))
        R[:, i, i] = 1.0
        R[:, j, j] = c
        R[:, k, k] = c
        R[:, j, k] = -s
        R[:, k, j] = s
        return R
    K = skew(axis)
    return np.eye(3) + s[:, None, None] * K + (1.0 - c)[:, None, None] * (K @ K)


def _times_joint_rotation(R: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``R @ Rot(axis, angle)`` (N, 3, 3), a new array; about a principal axis by mixing two columns."""
    principal = np.flatnonzero(np.abs(axis) == 1.0)
    if principal.size != 1:
        return R @ _joint_rotations(axis, angle)
    i = int(principal[0])
    j, k = (i + 1) % 3, (i + 2) % 3
    c, s = np.cos(angle)[:, None], (np.sin(angle) * axis[i])[:, None]
    out = np.empty(np.broadcast_shapes(R.shape, (angle.shape[0], 3, 3)))
    Rj, Rk = R[..., j], R[..., k]
    out[..., i] = R[..., i]
    out[..., j] = c * Rj + s * Rk  # Rot e_j = c e_j + s e_k
    out[..., k] = c * Rk - s * Rj  # Rot e_k = c e_k - s e_j
    return out


def _numpy_chain(
    chain: Chain,
    t: np.ndarray,
    frames: list[np.ndarray] | None = None,
    links: list[tuple[np.ndarray, np.ndarray]] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tip poses (N, 4, 4) and each joint's origin and axis in base axes (n, N, 3).

    With ``frames`` a list, each joint's rotation before its motion (N, 3, 3) is appended;
    with ``links`` a list, each joint's child link frame ``(R (N, 3, 3), p (N, 3))`` after it.
    """
    N, n = t.shape
    prismatic = chain.prismatic
    R = None  # None: identity (skips the products a base-aligned first joint does not need)
    p = np.zeros((N, 3))
    origins = np.empty((n, N, 3))
    axes_base = np.empty((n, N, 3))
    for k in range(n):
        M = chain.placements[k]
        if R is None:
            p = p + M[:3, 3]
            R = None if np.array_equal(M[:3, :3], np.eye(3)) else np.broadcast_to(M[:3, :3], (N, 3, 3))
        else:
            if np.any(M[:3, 3]):
                p = p + rotate(R, M[:3, 3])
            if not np.array_equal(M[:3, :3], np.eye(3)):
                R = matmul3(R, M[:3, :3])
        origins[k] = p
        axes_base[k] = chain.axes[k] if R is None else rotate(R, chain.axes[k])
        if frames is not None:
            frames.append(np.broadcast_to(np.eye(3), (N, 3, 3)) if R is None else R)
        if prismatic[k]:  # translate along the axis, keep the rotation
            p = p + t[:, k, None] * axes_base[k]
        else:
            R = (
                _joint_rotations(chain.axes[k], t[:, k])
                if R is None
                else _times_joint_rotation(R, chain.axes[k], t[:, k])
            )
        if links is not None:  # (a first prismatic joint on a base-aligned chain leaves R at identity)
            links.append((np.broadcast_to(np.eye(3), (N, 3, 3)) if R is None else R, p))
    T = np.zeros((N, 4, 4))
    if R is None:
        R = np.broadcast_to(np.eye(3), (N, 3, 3))
    T[:, :3, :3] = matmul3(R, chain.T_last_tip[:3, :3])
    T[:, :3, 3] = p + rotate(R, chain.T_last_tip[:3, 3])
    T[:, 3, 3] = 1.0
    return T, origins, axes_base


def _numpy_fk_jacobian(chain: Chain, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T, origins, w = _numpy_chain(chain, t)
    # Tip twist per joint in base axes: w = axis, v = w x (p_tip - origin); then tip axes.
    # A prismatic joint: v = axis, w = 0.
    v = np.cross(w, T[None, :, :3, 3] - origins)
    prismatic = chain.prismatic
    if prismatic.any():
        v[prismatic] = w[prismatic]
        w = w.copy()
        w[prismatic] = 0.0
    R_t = np.swapaxes(T[:, :3, :3], 1, 2)
    J = np.empty((t.shape[0], 6, t.shape[1]))
    J[:, :3, :] = np.einsum("nij,knj->nik", R_t, v)
    J[:, 3:, :] = np.einsum("nij,knj->nik", R_t, w)
    return T, J


def joint_frames(chain: Chain, t_rad: np.ndarray) -> np.ndarray:
    """Each joint's frame before its own rotation, in the base frame (N, n_joints, 4, 4).

    Joint k's frame is placement k composed onto joint k-1's frame after its rotation.
    """
    t = _check(chain, t_rad)
    rotations: list[np.ndarray] = []
    _, origins, _ = _numpy_chain(chain, t, rotations)
    F = np.zeros((t.shape[0], t.shape[1], 4, 4))
    F[:, :, :3, :3] = np.stack(rotations, axis=1)
    F[:, :, :3, 3] = np.swapaxes(origins, 0, 1)
    F[:, :, 3, 3] = 1.0
    return F


def link_frames(chain: Chain, t_rad: np.ndarray) -> np.ndarray:
    """``T_base_link`` (N, n_joints + 1, 4, 4) of every link: index 0 the base (identity),
    index k the child link of joint k (``chain.link_names[k]``); the last one times
    ``chain.T_last_tip`` is :func:`fk`."""
    t = _check(chain, t_rad)
    links: list[tuple[np.ndarray, np.ndarray]] = []
    _numpy_chain(chain, t, links=links)
    T = np.zeros((t.shape[0], t.shape[1] + 1, 4, 4))
    T[:, 0] = np.eye(4)
    for k, (R, p) in enumerate(links, start=1):
        T[:, k, :3, :3] = R
        T[:, k, :3, 3] = p
    T[:, 1:, 3, 3] = 1.0
    return T


def joint_axes(chain: Chain, t_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's axis line in the base frame: origins and unit directions (N, n_joints, 3)."""
    _, origins, axes_base = _numpy_chain(chain, _check(chain, t_rad))
    return np.swapaxes(origins, 0, 1), np.swapaxes(axes_base, 0, 1)


def fk(chain: Chain, t_rad: np.ndarray, backend: str = "numpy") -> np.ndarray:
    """``T_base_tip`` (N, 4, 4) at joint angles ``t_rad`` (N, n_joints) [rad]."""
    t = _check(chain, t_rad)
    if backend == "numpy":
        return _numpy_chain(chain, t)[0]
    if backend == "torch" and not chain.prismatic.any():
        from optcal.kinematics.torch_kinematics import fk_torch  # lazy: torch is optional

        return fk_torch(chain, t)
    if backend == "torch":
        return _numpy_chain(chain, t)[0]
    return fk_jacobian(chain, t, backend)[0]


def fk_jacobian(chain: Chain, t_rad: np.ndarray, backend: str = "numpy") -> tuple[np.ndarray, np.ndarray]:
    """``(T_base_tip (N, 4, 4), J_local (N, 6, n_joints))`` at ``t_rad`` (N, n_joints).

    ``J_local[i, :, k]`` is the twist ``[v; w]`` of the tip frame in its own
    axes per rad of joint k ([m/rad], [rad/rad]).
    """
    t = _check(chain, t_rad)
    if backend == "numpy" or (backend == "torch" and chain.prismatic.any()):
        return _numpy_fk_jacobian(chain, t)
    if backend == "pinocchio":
        out = [chain.fk_jacobian_pinocchio(ti) for ti in t]
        return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])
    if backend == "torch":
        from optcal.kinematics.torch_kinematics import fk_jacobian_torch  # lazy: torch is optional

        return fk_jacobian_torch(chain, t)
    raise ArgumentError("backend", f"must be one of {', '.join(BACKENDS)} (a kinematics backend), got '{backend}'")
