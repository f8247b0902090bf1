"""Closed-form inverse kinematics of 7R arms with a spherical shoulder and a spherical wrist.

The class: axes 1-2-3 meet in one point S (shoulder), axes 5-6-7 meet in one
point W (wrist), joint 4 (elbow) changes the distance |SW|. The KUKA LBR iiwa
is the first model of it; nothing here knows its numbers. Every point, axis
and sign is read from the :class:`~optcal.kinematics.chain.Chain` at zero configuration,
in the product-of-exponentials form (base frame, zero configuration ``M``)::

    T_base_flange(q) = Rot_S(q1, q2, q3) · Rot_elbow(q4) · Rot_W(q5, q6, q7) · M

For a target flange pose the wrist point is fixed, so |SW| fixes q4 (two
signs); the shoulder-elbow-wrist triangle may then turn about the SW line by
the elbow (arm) angle psi; each spherical joint splits its rotation into three
angles with two signs of the middle one. A pose has 8 branches per psi,
indexed ``b = 4 * elbow + 2 * shoulder + wrist`` (0: + sign, 1: - sign of
the acos). psi = 0 puts the elbow axis (its part normal to SW) along
``SW x axis 1`` (``SW x axis 2`` where SW is along axis 1); for the iiwa that
is a3 = 0 with a2 > 0 (a3 = 0 with a2 < 0 is psi = pi).

:func:`optcal.planners.reachability.elbow_sweep.reachability` sweeps psi over a grid and keeps the solution with the
most margin to the joint limits (a :class:`optcal.planners.reachability.reachability.Reachability`);
:func:`optcal.planners.reachability.numeric_ik.numeric_reachability` is the generic (iterative,
seeded) fallback for measurers outside the class, and
:func:`optcal.planners.reachability.measurer.measurer_reachability` picks between them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError, ModelError
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk, joint_axes
from optcal.kinematics.rigid_motion import matmul3, rotate, skew
from optcal.planners.reachability.ik_vectors import (
    BLAS_ONE_THREAD,
    EDGE_TOL,
    axis_rotations,
    cross,
    orthonormal_frame,
    outer_terms,
    rodrigues,
    small_matmul,
    unit,
    wrap_angle,
)
from optcal.planners.reachability.reachability import check_flange_poses
from optcal.planners.reachability.spherical_group import MEET_TOL_M, SphericalGroup, meeting_point

__all__ = ["SWEEP_DTYPE", "PreparedPoses", "SphericalArm", "check_chunk_size"]

SWEEP_DTYPE = np.float32  # the psi sweep only ranks solutions: the winner is recomputed in float64


class PreparedPoses(NamedTuple):
    """psi-independent data of a batch of n poses (see :meth:`SphericalArm._prepare`)."""

    q4: np.ndarray  # (n, 2) [rad]
    f0: tuple[np.ndarray, ...]  # 3 x (n, 3): target SW frame
    f3: tuple[np.ndarray, ...]  # 3 x (n, 2, 3): SW frame in the zero-config shoulder, per elbow branch
    R_G: np.ndarray  # (n, 3, 3): flange rotation times the zero-config one transposed
    coef: np.ndarray  # (n, 2, 10, 3)

    def rows(self, sl: slice | np.ndarray) -> PreparedPoses:
        """The poses ``sl`` (a slice or an index array) of the batch."""
        return PreparedPoses(
            self.q4[sl],
            tuple(v[sl] for v in self.f0),
            tuple(v[sl] for v in self.f3),
            self.R_G[sl],
            self.coef[sl],
        )


_ENTRIES_ROW = np.array([0, 1, 2, 0, 0])  # entries (0,0), (1,0), (2,0), (0,1), (0,2) of X R Y^T
_ENTRIES_COL = np.array([0, 0, 0, 1, 2])


@dataclass(frozen=True, eq=False)
class SphericalArm:
    """A 7R arm with a spherical shoulder, an elbow and a spherical wrist, read from a chain.

    Attributes (base frame, zero configuration):
        chain: the chain it was read from (its limits are not used by :meth:`solve`).
        shoulder_m: (3,) point S where axes 1-3 meet [m].
        wrist_m: (3,) point W where axes 5-7 meet at zero configuration [m].
        wrist_in_flange_m: (3,) W in the flange frame [m] (constant).
        elbow_origin_m, elbow_axis: (3,) a point on axis 4 [m] and its unit direction.
        reach_m: (min, max) shoulder-wrist distance the elbow allows [m].
    """

    chain: Chain
    shoulder_m: np.ndarray
    wrist_m: np.ndarray
    wrist_in_flange_m: np.ndarray
    elbow_origin_m: np.ndarray
    elbow_axis: np.ndarray
    reach_m: tuple[float, float]
    _axes: np.ndarray = field(repr=False)
    _R_zero: np.ndarray = field(repr=False)
    _elbow: tuple[float, float, float, np.ndarray, np.ndarray] = field(repr=False)
    _shoulder: SphericalGroup = field(repr=False)
    _wrist: SphericalGroup = field(repr=False)

    @classmethod
    def from_chain(cls, chain: Chain) -> SphericalArm:
        """Read the arm from ``chain``; ModelError naming the failed condition if not of the class."""
        if chain.n_joints != 7:
            raise ModelError(
                f"chain '{chain.name}' has {chain.n_joints} joints; a spherical-shoulder, "
                "spherical-wrist arm has 7"
            )
        origins, axes = (a[0] for a in joint_axes(chain, np.zeros((1, 7))))
        S = meeting_point(origins[:3], axes[:3], "123")
        W = meeting_point(origins[4:], axes[4:], "567")
        M = fk(chain, np.zeros((1, 7)))[0]
        a4, o4 = axes[3], origins[3]
        p, r = S - o4, W - o4
        r_perp = r - (r @ a4) * a4
        alpha, beta = p @ r_perp, p @ np.cross(a4, r)
        rho4 = float(np.hypot(alpha, beta))
        if rho4 < MEET_TOL_M:
            raise ModelError(
                "joint 4 does not change the shoulder-wrist distance (axis 4 passes through "
                "the shoulder or the wrist point): the elbow cannot be solved in closed form"
            )
        # |SW|^2 = d0 - 2 (alpha cos q4 + beta sin q4)
        d0 = float(r @ r + p @ p - 2.0 * (p @ a4) * (r @ a4))
        reach = (float(np.sqrt(max(d0 - 2 * rho4, 0.0))), float(np.sqrt(d0 + 2 * rho4)))
        return cls(
            chain=chain,
            shoulder_m=S,
            wrist_m=W,
            wrist_in_flange_m=M[:3, :3].T @ (W - M[:3, 3]),
            elbow_origin_m=o4,
            elbow_axis=a4,
            reach_m=reach,
            _axes=axes,
            _R_zero=M[:3, :3],
            _elbow=(d0, rho4, float(np.arctan2(beta, alpha)), p, r),
            _shoulder=SphericalGroup.build(*axes[:3]),
            _wrist=SphericalGroup.build(*axes[4:]),
        )

    # -- the per-target geometry ------------------------------------------------------------

    def _elbow_frame(self, q4: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u3, n3, b3) (..., 3): SW direction and the elbow-axis normal in the zero-config shoulder frame."""
        _, _, _, p, r = self._elbow
        a4 = self.elbow_axis
        u3 = unit(rodrigues(a4, q4, r) - p)
        n3 = a4 - np.einsum("...i,i->...", u3, a4)[..., None] * u3
        size = np.linalg.norm(n3, axis=-1, keepdims=True)
        fallback = unit(cross(u3, orthonormal_frame(a4)[1]))  # axis 4 along SW: any normal
        n3 = np.where(size > 1e-6, n3 / np.maximum(size, 1e-300), fallback)
        return u3, n3, cross(u3, n3)

    def _target_frame(self, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u0, n0, b0) (N, 3): target SW direction and the psi = 0 normal (SW x axis 1, or axis 2)."""
        u0 = unit(v0)
        n0 = cross(u0, self._axes[0])
        n0_alt = cross(u0, self._axes[1])
        n0 = unit(np.where(np.linalg.norm(n0, axis=1, keepdims=True) > 1e-3, n0, n0_alt))
        return u0, n0, cross(u0, n0)

    def _wrist_vector(self, T: np.ndarray) -> np.ndarray:
        """Shoulder-to-wrist vectors (N, 3) [m] of flange poses (N, 4, 4)."""
        return T[:, :3, 3] + rotate(T[:, :3, :3], self.wrist_in_flange_m) - self.shoulder_m

    def _elbow_angles(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-target elbow angles q4 (n, 2) [rad] (NaN: out of reach) and wrist vectors (n, 3) [m]."""
        d0, rho4, phi4, _, _ = self._elbow
        v0 = self._wrist_vector(T)
        x4 = (d0 - np.einsum("ni,ni->n", v0, v0)) / (2.0 * rho4)
        x4[np.abs(x4) > 1.0 + EDGE_TOL] = np.nan
        delta4 = np.arccos(np.clip(x4, -1.0, 1.0))
        return wrap_angle(np.stack([phi4 + delta4, phi4 - delta4], axis=1)), v0

    def _frames(
        self, T: np.ndarray, elbow: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[
        np.ndarray,
        tuple[np.ndarray, np.ndarray, np.ndarray],
        tuple[np.ndarray, np.ndarray, np.ndarray],
        np.ndarray,
    ]:
        """Per-target elbow angles (n, 2) and the frames the shoulder rotation maps between.

        ``elbow``: ``(q4, v0)`` of :meth:`_elbow_angles` when already computed for ``T``.
        """
        q4, v0 = self._elbow_angles(T) if elbow is None else elbow
        R_G = matmul3(T[:, :3, :3], self._R_zero.T)
        return q4, self._target_frame(v0), self._elbow_frame(q4), R_G

    def _coefficients(
        self, q4: np.ndarray, f0: tuple[np.ndarray, ...], f3: tuple[np.ndarray, ...], R_G: np.ndarray
    ) -> np.ndarray:
        """(n, e, 10, 3): shoulder then wrist entries, each ``k0 + k1 cos psi + k2 sin psi``, for the e
        elbow branches of q4 (n, e) (2, or the one a caller asks for).

        ``R_s(psi) = u0 u3^T + cos psi (n0 n3^T + b0 b3^T) + sin psi (b0 n3^T - n0 b3^T)``
        and ``R_w = R4^T R_s^T R_G``; the entries of ``X a b^T Y^T`` are ``(X a)_i (Y b)_j``.
        """
        n, e = q4.shape
        i, j = _ENTRIES_ROW, _ENTRIES_COL
        F0 = np.stack(f0, axis=1)  # (n, 3, 3): rows u0, n0, b0
        F3 = np.stack(f3, axis=2)  # (n, 2, 3, 3): rows u3, n3, b3
        sh, wr = self._shoulder, self._wrist
        L = small_matmul(F0, sh.X.T)[:, None, :, i]  # (n, 1, 3 vectors, 5)
        R = small_matmul(F3, sh.Y.T)[..., j]
        coef = np.empty((n, e, 10, 3))
        outer_terms(L, R, coef[:, :, :5])
        # wrist: L = X_w R4^T a (a in u3, n3, b3), R = Y_w R_G^T b (b in u0, n0, b0)
        a4 = self.elbow_axis
        par = np.outer(wr.X @ a4, a4)
        A = np.concatenate([par, wr.X - par, wr.X @ skew(a4)]).T  # (3, 9)
        P = small_matmul(F3, A).reshape(n, e, 3, 3, 3)
        c4, s4 = np.cos(q4)[:, :, None, None], np.sin(q4)[:, :, None, None]
        L = (P[..., 0, :] + c4 * P[..., 1, :] - s4 * P[..., 2, :])[..., i]
        G = small_matmul(R_G, wr.Y.T)  # R_G Y_w^T
        R = matmul3(F0, G)[:, None, :, j]
        outer_terms(L, R, coef[:, :, 5:])
        coef[:, :, 5:, 2] *= -1.0  # R_s^T turns the sin term round: n3 b0^T - b3 n0^T
        return coef

    def _prepare(self, T: np.ndarray, elbow: tuple[np.ndarray, np.ndarray] | None = None) -> PreparedPoses:
        """Everything of a batch of poses (n, 4, 4) that does not depend on psi (``elbow``: see
        :meth:`_frames`)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            q4, f0, f3, R_G = self._frames(T, elbow)
            return PreparedPoses(q4, f0, f3, R_G, self._coefficients(q4, f0, f3, R_G))

    def _sweep_values(
        self, prep: PreparedPoses, psi: np.ndarray, dtype: npt.DTypeLike = np.float64
    ) -> np.ndarray:
        """The ten entries (10, n, 2, M) at each pose, elbow branch and psi (M,), in ``dtype``."""
        basis = np.stack([np.ones_like(psi), np.cos(psi), np.sin(psi)]).astype(dtype, copy=False)
        n, M = prep.coef.shape[0], psi.size
        C = prep.coef.transpose(2, 0, 1, 3).reshape(10, 2 * n, 3).astype(dtype, copy=False)
        rows = max(1, BLAS_ONE_THREAD // (3 * M))  # see small_matmul
        if 2 * n <= rows:
            return np.matmul(C, basis).reshape(10, n, 2, M)
        out = np.empty((10, 2 * n, M), dtype=dtype)
        for k in range(0, 2 * n, rows):
            np.matmul(C[:, k : k + rows], basis, out=out[:, k : k + rows])
        return out.reshape(10, n, 2, M)

    def _angles(
        self, prep: PreparedPoses, psi: np.ndarray
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """Joint angles: q4 (n, 2) [elbow branch]; shoulder, wrist: 3 x (2, n, 2, M) [rad], in [-pi, pi].

        Axes of the shoulder and wrist angles: own branch, target, elbow branch, psi.
        """
        with np.errstate(invalid="ignore", divide="ignore"):
            vals = self._sweep_values(prep, psi)
            *sh, s_lock = self._shoulder.angles(vals[:5])
            *wr, w_lock = self._wrist.angles(vals[5:])
        n, e, m = np.nonzero(s_lock | w_lock)
        if n.size:
            _, sh_k, wr_k = self._element_angles(prep, n, e, psi[m])
            for full, part in zip(sh + wr, sh_k + wr_k, strict=True):
                full[:, n, e, m] = part
        return prep.q4, tuple(sh), tuple(wr)

    def _element_angles(
        self, prep: PreparedPoses, n: np.ndarray, e: np.ndarray, psi: np.ndarray
    ) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
        """Exact angles of K single elements (pose n, elbow branch e, psi) (K,), locks refined.

        Returns q4 (K,) and shoulder, wrist: 3 x (2, K) [rad].
        """
        basis = np.stack([np.ones_like(psi), np.cos(psi), np.sin(psi)])
        with np.errstate(invalid="ignore", divide="ignore"):
            C = prep.coef[n, e]  # (K, 10, 3)
            vals = (C[..., 0] + C[..., 1] * basis[1][:, None] + C[..., 2] * basis[2][:, None]).T
            *sh, s_lock = self._shoulder.angles(vals[:5])
            *wr, w_lock = self._wrist.angles(vals[5:])
        q4 = prep.q4[n, e]
        c, s = basis[1][:, None, None], basis[2][:, None, None]
        for group, (ta, tb, tc), lock, is_wrist in (
            (self._shoulder, sh, s_lock, False),
            (self._wrist, wr, w_lock, True),
        ):
            k = np.flatnonzero(lock)
            if k.size == 0:
                continue
            u0, n0, b0 = (v[n[k]][:, :, None] for v in prep.f0)
            u3, n3, b3 = (v[n[k], e[k]][:, None, :] for v in prep.f3)
            R = u0 * u3 + c[k] * (n0 * n3 + b0 * b3) + s[k] * (b0 * n3 - n0 * b3)
            if is_wrist:  # R_w = R4^T R_s^T R_G
                R4_t = np.swapaxes(axis_rotations(self.elbow_axis, q4[k]), 1, 2)
                R = R4_t @ np.swapaxes(R, 1, 2) @ prep.R_G[n[k]]
            for b in range(2):
                tc[b, k] = group.refine_last(R, ta[b, k], tb[b, k])
        return q4, sh, wr

    # -- public -----------------------------------------------------------------------------

    def solve(self, T_base_flange: np.ndarray, psi_rad: np.ndarray, chunk_size: int = 512) -> np.ndarray:
        """All solutions ``q`` (N, M, 8, 7) [rad] for flange poses (N, 4, 4) and elbow angles (M,).

        Branch ``b = 4 * elbow + 2 * shoulder + wrist`` (see the module docstring);
        angles in [-pi, pi]; NaN where a branch has no solution (target out of
        reach, or a non-orthogonal spherical group cannot make that rotation).
        Joint limits are not applied.
        """
        T = check_flange_poses(T_base_flange)
        psi = _check_psi(psi_rad)
        out = np.empty((T.shape[0], psi.size, 8, 7))
        step = check_chunk_size(chunk_size)
        for start in range(0, T.shape[0], step):
            sl = slice(start, start + step)
            q4, sh, wr = self._angles(self._prepare(T[sl]), psi)
            n = q4.shape[0]
            shape = (n, 2, psi.size, 2, 2)
            cols = [np.broadcast_to(q4[:, :, None, None, None], shape)]
            cols[:0] = [np.broadcast_to(np.moveaxis(t, 0, -1)[..., :, None], shape) for t in sh]
            cols += [np.broadcast_to(np.moveaxis(t, 0, -1)[..., None, :], shape) for t in wr]
            q = np.stack(cols, axis=-1).transpose(0, 2, 1, 3, 4, 5).reshape(n, psi.size, 8, 7)
            out[sl] = wrap_angle(q)
        return out

    def arm_angle(self, q_rad: npt.ArrayLike) -> np.ndarray:
        """Elbow angle psi (N,) [rad] of configurations (N, 7), as :meth:`solve` measures it."""
        q = np.asarray(q_rad, dtype=float)
        if q.ndim != 2 or q.shape[1] != 7:
            raise ArgumentError("q_rad", f"must have shape (N, 7), got {q.shape}")
        _, n0, b0 = self._target_frame(self._wrist_vector(fk(self.chain, q)))
        n = self._elbow_frame(q[:, 3])[1]
        for k in (2, 1, 0):  # the shoulder rotation Rot(a1, q1) Rot(a2, q2) Rot(a3, q3)
            n = rodrigues(self._axes[k], q[:, k], n)
        return np.arctan2(np.einsum("ni,ni->n", n, b0), np.einsum("ni,ni->n", n, n0))


def check_chunk_size(chunk_size: int) -> int:
    if int(chunk_size) < 1:
        raise ArgumentError("chunk_size", f"must be a positive integer, got {chunk_size}")
    return int(chunk_size)


def _check_psi(psi_rad: npt.ArrayLike) -> np.ndarray:
    psi = np.asarray(psi_rad, dtype=float)
    if psi.ndim != 1 or psi.size == 0 or not np.all(np.isfinite(psi)):
        raise ArgumentError("psi_rad", f"must be a non-empty finite array of shape (M,), got shape {psi.shape}")
    return psi


