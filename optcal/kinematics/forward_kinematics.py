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

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.kinematics.backend_choice import fastest_backend
from optcal.kinematics.chain import Chain
from optcal.kinematics.rigid_motion import skew

__all__ = [
    "BACKENDS", "Columns", "fastest_backend", "fk", "fk_jacobian", "joint_axes", "joint_frames", "link_columns", "link_frames",
    "link_poses",
]

BACKENDS = ("numpy", "pinocchio", "torch")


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


@dataclass(frozen=True)
class _Step:
    """What one joint of a chain does, read once from its placement and axis (see :func:`_steps`)."""

    shift: np.ndarray  # (3,) the placement's translation
    shift_nz: np.ndarray  # its nonzero entries
    turn: np.ndarray | None  # (3, 3) the placement's rotation; None: identity
    axis: np.ndarray  # (3,) unit axis
    axis_nz: np.ndarray  # its nonzero entries
    principal: int  # the axis's index when it is a principal axis (either sign), else -1
    prismatic: bool


_STEPS: dict[bytes, tuple[_Step, ...]] = {}
_MAX_STEPS = 256  # chains remembered (a geometric calibration moves the placements at each step)


def _steps(chain: Chain) -> tuple[_Step, ...]:
    """The chain's joints as :class:`_Step` s, remembered by their placements, axes and types."""
    prismatic = chain.prismatic[: len(chain.placements)]  # (a chain cut after a joint keeps all its types)
    key = chain.placements.tobytes() + chain.axes.tobytes() + prismatic.tobytes()
    found = _STEPS.get(key)
    if found is None:
        found = tuple(
            _Step(
                M[:3, 3].copy(),
                np.flatnonzero(M[:3, 3]),
                None if np.array_equal(M[:3, :3], np.eye(3)) else M[:3, :3].copy(),
                np.array(a, dtype=float),
                np.flatnonzero(a),
                int(np.flatnonzero(np.abs(a) == 1.0)[0]) if np.count_nonzero(np.abs(a) == 1.0) == 1 else -1,
                bool(pk),
            )
            for M, a, pk in zip(chain.placements, chain.axes, prismatic, strict=True)
        )
        if len(_STEPS) >= _MAX_STEPS:
            _STEPS.clear()
        _STEPS[key] = found
    return found


Columns = tuple[np.ndarray, np.ndarray, np.ndarray]
"""A stack of rotations (N, 3, 3) as its three columns (N, 3) each: the products below on contiguous rows
(the columns of an (N, 3, 3) array are strided), element by element the same arithmetic."""


def _stacked(cols: Columns) -> np.ndarray:
    """The rotations (N, 3, 3) of their columns."""
    return np.stack(cols, axis=-1)


def _columns(R: np.ndarray) -> Columns:
    return R[..., 0], R[..., 1], R[..., 2]


def _rotate(cols: Columns, v: np.ndarray, nz: np.ndarray) -> np.ndarray:
    """:func:`~optcal.kinematics.rigid_motion.rotate` of rotations given by their columns."""
    if nz.size == 0:
        return np.zeros(cols[0].shape)
    out = cols[nz[0]] * v[nz[0]]
    for i in nz[1:]:
        out += cols[i] * v[i]
    return out


def _times_matrix(cols: Columns, B: np.ndarray) -> Columns:
    """The columns of ``matmul3(R, B)`` for a constant B (3, 3): the same products, summed in the same order."""
    out = []
    for j in range(3):
        c = cols[0] * B[0, j]
        c += cols[1] * B[1, j]
        c += cols[2] * B[2, j]
        out.append(c)
    return out[0], out[1], out[2]


def _times_turn(cols: Columns, step: _Step, angle: np.ndarray) -> Columns:
    """The columns of ``R @ Rot(axis, angle)`` (new arrays but the one a principal axis keeps); about a
    principal axis by mixing two columns."""
    if step.principal < 0:
        return _columns(_stacked(cols) @ _joint_rotations(step.axis, angle))
    i = step.principal
    j, k = (i + 1) % 3, (i + 2) % 3
    c, s = np.cos(angle)[:, None], (np.sin(angle) * step.axis[i])[:, None]
    out = list(cols)
    Rj, Rk = cols[j], cols[k]
    out[j] = c * Rj + s * Rk  # Rot e_j = c e_j + s e_k
    out[k] = c * Rk - s * Rj  # Rot e_k = c e_k - s e_j
    return out[0], out[1], out[2]


def _numpy_chain(
    chain: Chain,
    t: np.ndarray,
    frames: list[np.ndarray] | None = None,
    links: list[tuple[Columns, np.ndarray]] | None = None,
    axes: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tip poses (N, 4, 4) and each joint's origin and axis in base axes (n, N, 3).

    With ``frames`` a list, each joint's rotation before its motion (N, 3, 3) is appended;
    with ``links`` a list, each joint's child link frame ``(R's columns (3 x (N, 3)), p (N, 3))`` after it.
    ``axes=False``: the origins and axes are not filled in (uninitialised; the prismatic joints' axes
    aside, the tip poses and frames do not use them).
    """
    N, n = t.shape
    R: Columns | None = None  # None: identity (skips the products a base-aligned first joint does not need)
    p = np.zeros((N, 3))
    origins = np.empty((n, N, 3))
    axes_base = np.empty((n, N, 3))
    for k, step in enumerate(_steps(chain)):
        if R is None:
            p = p + step.shift
            R = None if step.turn is None else _columns(np.broadcast_to(step.turn, (N, 3, 3)))
        else:
            if step.shift_nz.size:
                p = p + _rotate(R, step.shift, step.shift_nz)
            if step.turn is not None:
                R = _times_matrix(R, step.turn)
        if axes or step.prismatic:
            origins[k] = p
            axes_base[k] = step.axis if R is None else _rotate(R, step.axis, step.axis_nz)
        if frames is not None:
            frames.append(np.broadcast_to(np.eye(3), (N, 3, 3)) if R is None else _stacked(R))
        if step.prismatic:  # translate along the axis, keep the rotation
            p = p + t[:, k, None] * axes_base[k]
        else:
            R = _columns(_joint_rotations(step.axis, t[:, k])) if R is None else _times_turn(R, step, t[:, k])
        if links is not None:  # (a first prismatic joint on a base-aligned chain leaves R at identity)
            links.append((_columns(np.broadcast_to(np.eye(3), (N, 3, 3))) if R is None else R, p))
    T = np.zeros((N, 4, 4))
    if R is None:
        R = _columns(np.broadcast_to(np.eye(3), (N, 3, 3)))
    for j, col in enumerate(_times_matrix(R, chain.T_last_tip[:3, :3])):
        T[:, :3, j] = col
    T[:, :3, 3] = p + _rotate(R, chain.T_last_tip[:3, 3], np.flatnonzero(chain.T_last_tip[:3, 3]))
    T[:, 3, 3] = 1.0
    return T, origins, axes_base


def _numpy_fk_jacobian(chain: Chain, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T, origins, w = _numpy_chain(chain, t)
    # Tip twist per joint in base axes: w = axis, v = w x (p_tip - origin); then tip axes.
    # A prismatic joint: v = axis, w = 0.
    d = T[None, :, :3, 3] - origins
    v = np.empty_like(w)  # w x d, written out (np.cross costs more than the products on small stacks)
    v[..., 0] = w[..., 1] * d[..., 2] - w[..., 2] * d[..., 1]
    v[..., 1] = w[..., 2] * d[..., 0] - w[..., 0] * d[..., 2]
    v[..., 2] = w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]
    prismatic = chain.prismatic
    if prismatic.any():
        v[prismatic] = w[prismatic]
        w = w.copy()
        w[prismatic] = 0.0
    # J[n, :3, k] = R_n^T v[k, n] (and w below 3): three broadcast products, as matmul3 does (an
    # einsum of these small blocks is about 4x slower); the same sums in the same order
    J = np.empty((t.shape[0], 6, t.shape[1]))
    R = T[:, :3, :3]
    for rows, x in ((slice(0, 3), np.moveaxis(v, 0, 2)), (slice(3, 6), np.moveaxis(w, 0, 2))):
        out = R[:, 0, :, None] * x[:, 0, None, :]
        out += R[:, 1, :, None] * x[:, 1, None, :]
        out += R[:, 2, :, None] * x[:, 2, None, :]
        J[:, rows, :] = out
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


def link_poses(chain: Chain, t_rad: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each joint's child link frame in the base frame as ``(R (N, 3, 3), p (N, 3))``, base to
    tip (``chain.link_names[1:]``): :func:`link_frames` without the 4 x 4 matrices."""
    return [(_stacked(cols), p) for cols, p in link_columns(chain, t_rad)]


def link_columns(chain: Chain, t_rad: np.ndarray) -> list[tuple[Columns, np.ndarray]]:
    """:func:`link_poses` with each rotation as its three columns ``(R[..., 0], R[..., 1], R[..., 2])``
    (N, 3) each, contiguous: the same numbers, without stacking them."""
    links: list[tuple[Columns, np.ndarray]] = []
    _numpy_chain(chain, _check(chain, t_rad), links=links, axes=False)
    return links


def link_frames(chain: Chain, t_rad: np.ndarray) -> np.ndarray:
    """``T_base_link`` (N, n_joints + 1, 4, 4) of every link: index 0 the base (identity),
    index k the child link of joint k (``chain.link_names[k]``); the last one times
    ``chain.T_last_tip`` is :func:`fk`."""
    t = _check(chain, t_rad)
    links: list[tuple[Columns, np.ndarray]] = []
    _numpy_chain(chain, t, links=links, axes=False)
    T = np.zeros((t.shape[0], t.shape[1] + 1, 4, 4))
    T[:, 0] = np.eye(4)
    for k, (R, p) in enumerate(links, start=1):
        for j in range(3):
            T[:, k, :3, j] = R[j]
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
        return _numpy_chain(chain, t, axes=False)[0]
    if backend == "torch" and not chain.prismatic.any():
        from optcal.kinematics.torch_kinematics import fk_torch  # lazy: torch is optional

        return fk_torch(chain, t)
    if backend == "torch":
        return _numpy_chain(chain, t, axes=False)[0]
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
