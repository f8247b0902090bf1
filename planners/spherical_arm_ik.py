"""Closed-form inverse kinematics of 7R arms with a spherical shoulder and a spherical wrist.

The class: axes 1-2-3 meet in one point S (shoulder), axes 5-6-7 meet in one
point W (wrist), joint 4 (elbow) changes the distance |SW|. The KUKA LBR iiwa
is the first model of it; nothing here knows its numbers. Every point, axis
and sign is read from the :class:`~optcal.chain.Chain` at zero configuration,
in the product-of-exponentials form (base frame, zero configuration ``M``)::

    T_base_flange(q) = Rot_S(q1, q2, q3) · Rot_elbow(q4) · Rot_W(q5, q6, q7) · M

For a target flange pose the wrist point is fixed, so |SW| fixes q4 (two
signs); the shoulder-elbow-wrist triangle may then turn about the SW line by
the elbow (arm) angle psi; each spherical joint splits its rotation into three
angles with two signs of the middle one. A pose has 8 branches per psi,
indexed ``b = 4 * elbow + 2 * shoulder + wrist`` (0: + sign, 1: - sign of
the acos). psi = 0 puts the elbow axis along ``SW x axis1`` (axis 2 where SW
is along axis 1); for the iiwa that is a3 = 0 with a2 > 0.

:func:`reachability` sweeps psi over a grid and keeps the solution with the
most margin to the joint limits; :func:`numeric_reachability` is the generic
(iterative, seeded) fallback for measurers outside the class, and
:func:`measurer_reachability` picks between them.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from optcal.chain import Chain
from optcal.errors import ModelError, SolverError
from optcal.forward_kinematics import fk, fk_jacobian, joint_axes
from optcal.rigid_motion import log_so3, right_jacobian_inv_so3

__all__ = [
    "REASONS",
    "Reachability",
    "SphericalArm",
    "measurer_reachability",
    "numeric_reachability",
    "reachability",
]

REASONS: dict[int, str] = {0: "ok", 1: "out of reach", 2: "joint limits"}
"""Words of :attr:`Reachability.reason` codes."""

CLOSED_FORM_METHOD = "closed-form (spherical shoulder and wrist, elbow angle swept)"
NUMERIC_METHOD = "numeric"

_MEET_TOL_M = 1e-9  # axes "meet" when the point is this close to each line
_PARALLEL_TOL = 1e-6  # |a x b| below this: parallel axes
_LOCK_TOL = 1e-12  # squared size of the off-axis part below which a spherical joint is "locked"
_EDGE_TOL = 1e-12  # acos arguments this far beyond +-1 still count (rounding at full stretch)
_SOLUTION_TOL = 1e-9  # [m] and [rad]: a closed-form solution that misses the target by more is a bug
_TWO_PI = 2.0 * np.pi


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rodrigues(axis: np.ndarray, angle, v):
    """``Rot(axis, angle) v`` for a fixed unit axis (3,), angles (...), vectors (..., 3)."""
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    par = (v @ axis)[..., None] * axis
    return par + c * (v - par) + s * np.cross(axis, v)


def _rotations(axis: np.ndarray, angle) -> np.ndarray:
    """Rotation matrices (K, 3, 3) about a fixed unit axis by angles (K,)."""
    return np.swapaxes(_rodrigues(axis, np.asarray(angle)[:, None], np.eye(3)[None]), 1, 2)


def _orthonormal_frame(e: np.ndarray) -> np.ndarray:
    """Rows ``e, x, y``: a right-handed orthonormal basis with ``x × y = e``."""
    h = np.eye(3)[np.argmin(np.abs(e))]
    x = _unit(h - (h @ e) * e)
    return np.stack([e, x, np.cross(e, x)])


def _meeting_point(origins: np.ndarray, axes: np.ndarray, names: str) -> np.ndarray:
    """The point nearest to three lines; ModelError unless they meet and are pairwise distinct."""
    for i in range(2):
        if np.linalg.norm(np.cross(axes[i], axes[i + 1])) < _PARALLEL_TOL:
            raise ModelError(f"axes {names[i]} and {names[i + 1]} are parallel: not a spherical joint group")
    P = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]
    point = np.linalg.solve(P.sum(0), np.einsum("kij,kj->i", P, origins))
    miss = np.linalg.norm(np.einsum("kij,kj->ki", P, point - origins), axis=1)
    if miss.max() > _MEET_TOL_M:
        raise ModelError(
            f"axes {names[0]}-{names[2]} do not meet in one point "
            f"(closest point misses them by up to {miss.max():.3g} m)"
        )
    return point


@dataclass(frozen=True, eq=False)
class _SphericalGroup:
    """Constants to split ``R = Rot(ea, ta) Rot(eb, tb) Rot(ec, tc)`` (axes in base, zero config).

    ``X`` (rows ea, xa, ya) and ``Y`` (rows ec, xc, yc) are the bases the
    five needed entries of ``X R Y^T`` are taken in: ``g = ea·R ec`` gives tb,
    ``u = R ec`` (off ea) gives ta, ``w = R^T ea`` (off ec) gives tc.
    """

    axes: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    k0: float  # g = k0 + rho cos(tb - phi)
    rho: float
    phi: float
    v_fold: np.ndarray  # (2, 3): off-ea part of Rot(eb, tb) ec = f0 + f1 x ± f2 sin(delta)
    z_fold: np.ndarray  # (2, 3): off-ec part of Rot(eb, -tb) ea, same form

    @classmethod
    def build(cls, ea, eb, ec) -> _SphericalGroup:
        X, Y = _orthonormal_frame(ea), _orthonormal_frame(ec)
        k0 = (ea @ eb) * (eb @ ec)
        a, b = ea @ ec - k0, ea @ np.cross(eb, ec)
        rho, phi = float(np.hypot(a, b)), float(np.arctan2(b, a))
        cphi, sphi = np.cos(phi), np.sin(phi)

        def fold(first, axis, other):
            # Rot(axis, t) first = par + cos t perp + sin t (axis x first), then t = phi ± delta
            par = (axis @ first) * axis
            V = np.stack([par, first - par, np.cross(axis, first)]) @ other[1:].T  # (3, 2)
            return np.stack([V[0], V[1] * cphi + V[2] * sphi, V[2] * cphi - V[1] * sphi], axis=1)

        v_fold = fold(ec, eb, X)
        # Rot(eb, -t) ea = par + cos t perp + sin t (ea x eb)
        par = (ea @ eb) * eb
        V = np.stack([par, ea - par, np.cross(ea, eb)]) @ Y[1:].T
        z_fold = np.stack([V[0], V[1] * cphi + V[2] * sphi, V[2] * cphi - V[1] * sphi], axis=1)
        return cls(np.stack([ea, eb, ec]), X, Y, float(k0), rho, phi, v_fold, z_fold)

    def angles(self, vals: np.ndarray):
        """Three angles (2, ...) [rad], one per sign of the middle one, from the entries (5, ...).

        ``vals`` = (g, u_x, u_y, w_x, w_y). Returns ``(ta, tb, tc, locked)``;
        NaN where the rotation is not of this form. ``locked`` (...) marks
        entries where ea, eb, ec' are nearly coplanar (tc must be refined).
        """
        g, ux, uy, wx, wy = vals
        uu = ux * ux + uy * uy
        ww = wx * wx + wy * wy
        # 1 -+ x from the off-axis parts: acos(g) loses half the digits near g = +-1
        one_m_g = np.where(g > 0.0, uu / (1.0 + np.abs(g)), 1.0 - g)
        one_p_g = np.where(g < 0.0, uu / (1.0 + np.abs(g)), 1.0 + g)
        x = (g - self.k0) / self.rho
        prod = ((self.k0 + self.rho - 1.0) + one_m_g) * ((self.rho - self.k0 - 1.0) + one_p_g)
        prod /= self.rho * self.rho
        prod[prod < -_EDGE_TOL] = np.nan
        sd = np.sqrt(np.maximum(prod, 0.0))
        delta = np.arctan2(sd, x)
        tb = np.stack([self.phi + delta, self.phi - delta])
        sd = np.stack([sd, -sd])
        f = self.v_fold
        vx = f[0, 0] + f[0, 1] * x + f[0, 2] * sd
        vy = f[1, 0] + f[1, 1] * x + f[1, 2] * sd
        ta = np.arctan2(vx * uy - vy * ux, vx * ux + vy * uy)
        f = self.z_fold
        zx = f[0, 0] + f[0, 1] * x + f[0, 2] * sd
        zy = f[1, 0] + f[1, 1] * x + f[1, 2] * sd
        tc = np.arctan2(wx * zy - wy * zx, wx * zx + wy * zy)
        return ta, tb, tc, np.minimum(uu, ww) < _LOCK_TOL

    def refine_last(self, R: np.ndarray, ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
        """tc (K,) from the rest ``Rot(eb, tb)^T Rot(ea, ta)^T R`` (K, 3, 3): exact in a lock."""
        Q = (
            np.swapaxes(_rotations(self.axes[1], tb), 1, 2)
            @ np.swapaxes(_rotations(self.axes[0], ta), 1, 2)
            @ R
        )
        vee = 0.5 * np.stack([Q[:, 2, 1] - Q[:, 1, 2], Q[:, 0, 2] - Q[:, 2, 0], Q[:, 1, 0] - Q[:, 0, 1]], 1)
        return np.arctan2(vee @ self.axes[2], 0.5 * (np.trace(Q, axis1=1, axis2=2) - 1.0))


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
    _elbow: tuple = field(repr=False)
    _shoulder: _SphericalGroup = field(repr=False)
    _wrist: _SphericalGroup = field(repr=False)

    @classmethod
    def from_chain(cls, chain: Chain) -> SphericalArm:
        """Read the arm from ``chain``; ModelError naming the failed condition if not of the class."""
        if chain.n_joints != 7:
            raise ModelError(
                f"chain '{chain.name}' has {chain.n_joints} joints; a spherical-shoulder, "
                "spherical-wrist arm has 7"
            )
        origins, axes = (a[0] for a in joint_axes(chain, np.zeros((1, 7))))
        S = _meeting_point(origins[:3], axes[:3], "123")
        W = _meeting_point(origins[4:], axes[4:], "567")
        M = fk(chain, np.zeros((1, 7)))[0]
        a4, o4 = axes[3], origins[3]
        p, r = S - o4, W - o4
        r_perp = r - (r @ a4) * a4
        alpha, beta = p @ r_perp, p @ np.cross(a4, r)
        rho4 = float(np.hypot(alpha, beta))
        if rho4 < _MEET_TOL_M:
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
            _shoulder=_SphericalGroup.build(*axes[:3]),
            _wrist=_SphericalGroup.build(*axes[4:]),
        )

    # -- the per-target geometry ------------------------------------------------------------

    def _elbow_frame(self, q4):
        """(u3, n3, b3) (..., 3): SW direction and the elbow-axis normal in the zero-config shoulder frame."""
        _, _, _, p, r = self._elbow
        a4 = self.elbow_axis
        u3 = _unit(_rodrigues(a4, q4, r) - p)
        n3 = a4 - (u3 @ a4)[..., None] * u3
        size = np.linalg.norm(n3, axis=-1, keepdims=True)
        fallback = _unit(np.cross(u3, _orthonormal_frame(a4)[1]))  # axis 4 along SW: any normal
        n3 = np.where(size > 1e-6, n3 / np.maximum(size, 1e-300), fallback)
        return u3, n3, np.cross(u3, n3)

    def _target_frame(self, v0):
        """(u0, n0, b0) (N, 3): target SW direction and the psi = 0 normal (SW x axis 1, or axis 2)."""
        u0 = _unit(v0)
        n0 = np.cross(u0, self._axes[0])
        n0_alt = np.cross(u0, self._axes[1])
        n0 = _unit(np.where(np.linalg.norm(n0, axis=1, keepdims=True) > 1e-3, n0, n0_alt))
        return u0, n0, np.cross(u0, n0)

    def _wrist_vector(self, T):
        """Shoulder-to-wrist vectors (N, 3) [m] of flange poses (N, 4, 4)."""
        return T[:, :3, 3] + T[:, :3, :3] @ self.wrist_in_flange_m - self.shoulder_m

    def _frames(self, T: np.ndarray):
        """Per-target elbow angles (n, 2) and the frames the shoulder rotation maps between."""
        d0, rho4, phi4, _, _ = self._elbow
        v0 = self._wrist_vector(T)
        x4 = (d0 - np.einsum("ni,ni->n", v0, v0)) / (2.0 * rho4)
        x4[np.abs(x4) > 1.0 + _EDGE_TOL] = np.nan
        delta4 = np.arccos(np.clip(x4, -1.0, 1.0))
        q4 = np.stack([phi4 + delta4, phi4 - delta4], axis=1)
        R_G = T[:, :3, :3] @ self._R_zero.T
        return q4, self._target_frame(v0), self._elbow_frame(q4), R_G

    def _coefficients(self, q4, f0, f3, R_G):
        """(n, 2, 10, 3): shoulder then wrist entries, each ``k0 + k1 cos psi + k2 sin psi``."""
        u0, n0, b0 = f0
        u3, n3, b3 = f3
        i, j = _ENTRIES_ROW, _ENTRIES_COL
        sh = self._shoulder
        X0 = [(v @ sh.X.T)[:, None, i] for v in f0]  # (n, 1, 5)
        Y3 = [(v @ sh.Y.T)[..., j] for v in f3]  # (n, 2, 5)
        shoulder = np.stack(
            [X0[0] * Y3[0], X0[1] * Y3[1] + X0[2] * Y3[2], X0[2] * Y3[1] - X0[1] * Y3[2]], axis=-1
        )
        wr = self._wrist
        # R_w = R4^T R_s^T R_G: entries of X_w R4^T a b^T R_G Y_w^T = (X_w R4^T a)(Y_w R_G^T b)
        P = [(_rodrigues(self.elbow_axis, -q4, v) @ wr.X.T)[..., i] for v in (u3, n3, b3)]
        Q = [(np.einsum("nji,nj->ni", R_G, v) @ wr.Y.T)[:, None, j] for v in (u0, n0, b0)]
        wrist = np.stack([P[0] * Q[0], P[1] * Q[1] + P[2] * Q[2], P[1] * Q[2] - P[2] * Q[1]], axis=-1)
        return np.concatenate([shoulder, wrist], axis=2)

    def _angles(self, T: np.ndarray, psi: np.ndarray):
        """Joint angles of a chunk: q4 (n, 2) [elbow branch]; shoulder, wrist: 3 x (2, n, 2, M) [rad].

        Axes of the shoulder and wrist angles: own branch, target, elbow branch, psi.
        """
        with np.errstate(invalid="ignore", divide="ignore"):
            q4, f0, f3, R_G = self._frames(T)
            coef = self._coefficients(q4, f0, f3, R_G)
            basis = np.stack([np.ones_like(psi), np.cos(psi), np.sin(psi)])
            vals = np.einsum("neki,im->knem", coef, basis)  # (10, n, 2, M)
            s1, s2, s3, s_lock = self._shoulder.angles(vals[:5])
            w5, w6, w7, w_lock = self._wrist.angles(vals[5:])
        if np.any(s_lock) or np.any(w_lock):
            self._refine_locks(q4, f0, f3, R_G, psi, (s1, s2, s3, s_lock), (w5, w6, w7, w_lock))
        return q4, (s1, s2, s3), (w5, w6, w7)

    def _refine_locks(self, q4, f0, f3, R_G, psi, shoulder, wrist):
        """Recompute the third angle of each spherical group where it is locked (in place)."""

        def R_shoulder(n, e, m):
            c, s = np.cos(psi[m])[:, None, None], np.sin(psi[m])[:, None, None]
            u0, n0, b0 = (v[n][:, :, None] for v in f0)
            u3, n3, b3 = (v[n, e][:, None, :] for v in f3)
            return u0 * u3 + c * (n0 * n3 + b0 * b3) + s * (b0 * n3 - n0 * b3)

        for group, (ta, tb, tc, lock), is_wrist in (
            (self._shoulder, shoulder, False),
            (self._wrist, wrist, True),
        ):
            n, e, m = np.nonzero(lock)
            if n.size == 0:
                continue
            R = R_shoulder(n, e, m)
            if is_wrist:
                R4 = np.swapaxes(_rotations(self.elbow_axis, q4[n, e]), 1, 2)
                R = R4 @ np.swapaxes(R, 1, 2) @ R_G[n]
            for k in range(2):
                tc[k, n, e, m] = group.refine_last(R, ta[k, n, e, m], tb[k, n, e, m])

    # -- public -----------------------------------------------------------------------------

    def solve(self, T_base_flange, psi_rad, chunk_size: int = 512) -> np.ndarray:
        """All solutions ``q`` (N, M, 8, 7) [rad] for flange poses (N, 4, 4) and elbow angles (M,).

        Branch ``b = 4 * elbow + 2 * shoulder + wrist`` (see the module docstring);
        angles in [-pi, pi]; NaN where a branch has no solution (target out of
        reach, or a non-orthogonal spherical group cannot make that rotation).
        Joint limits are not applied.
        """
        T = _check_poses(T_base_flange)
        psi = _check_psi(psi_rad)
        out = np.empty((T.shape[0], psi.size, 8, 7))
        for start in range(0, T.shape[0], _check_chunk(chunk_size)):
            sl = slice(start, start + chunk_size)
            q4, sh, wr = self._angles(T[sl], psi)
            n = q4.shape[0]
            shape = (n, 2, psi.size, 2, 2)
            cols = [np.broadcast_to(q4[:, :, None, None, None], shape)]
            cols[:0] = [np.broadcast_to(np.moveaxis(t, 0, -1)[..., :, None], shape) for t in sh]
            cols += [np.broadcast_to(np.moveaxis(t, 0, -1)[..., None, :], shape) for t in wr]
            q = np.stack(cols, axis=-1).transpose(0, 2, 1, 3, 4, 5).reshape(n, psi.size, 8, 7)
            out[sl] = _wrap(q)
        return out

    def arm_angle(self, q_rad) -> np.ndarray:
        """Elbow angle psi (N,) [rad] of configurations (N, 7), as :meth:`solve` measures it."""
        q = np.asarray(q_rad, dtype=float)
        if q.ndim != 2 or q.shape[1] != 7:
            raise ValueError(f"q_rad must have shape (N, 7), got {q.shape}")
        _, n0, b0 = self._target_frame(self._wrist_vector(fk(self.chain, q)))
        n = self._elbow_frame(q[:, 3])[1]
        for k in (2, 1, 0):  # the shoulder rotation Rot(a1, q1) Rot(a2, q2) Rot(a3, q3)
            n = _rodrigues(self._axes[k], q[:, k], n)
        return np.arctan2(np.einsum("ni,ni->n", n, b0), np.einsum("ni,ni->n", n, n0))


@dataclass(frozen=True, eq=False)
class Reachability:
    """Which flange poses an arm can reach within its limits, and how.

    Attributes:
        ok: (N,) a solution within ``[lower + margin, upper - margin]`` exists.
        q_rad: (N, 7) the solution with the most margin [rad] (nearest the middle
            of the limits modulo 2 pi); NaN rows where not ok.
        margin_rad: (N,) min over joints of that solution's distance to the
            limits [rad]; -inf where not ok.
        reason: (N,) code, words in :data:`REASONS` (0 ok, 1 out of reach, 2 joint limits).
    """

    ok: np.ndarray
    q_rad: np.ndarray
    margin_rad: np.ndarray
    reason: np.ndarray

    @property
    def reason_words(self) -> tuple[str, ...]:
        """:attr:`reason` as words, one per pose."""
        return tuple(REASONS[int(k)] for k in self.reason)


def _check_poses(T_base_flange) -> np.ndarray:
    T = np.asarray(T_base_flange, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"T_base_flange must have shape (N, 4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        row = int(np.flatnonzero(~np.isfinite(T).all(axis=(1, 2)))[0])
        raise ValueError(f"T_base_flange[{row}] is not finite")
    R = T[:, :3, :3]
    err = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((err > 1e-6) | (np.linalg.det(R) < 0) | np.any(T[:, 3] != [0, 0, 0, 1], axis=1))
    if bad.size:
        raise ValueError(
            f"T_base_flange[{bad[0]}] is not a rigid transform (rotation part not orthonormal "
            "to 1e-6, or last row not [0, 0, 0, 1])"
        )
    off = np.flatnonzero(err > 1e-13)
    if off.size:  # nearest rotation: the closed form reproduces an exact rigid motion
        T = T.copy()
        U, _, Vt = np.linalg.svd(R[off])
        T[off, :3, :3] = U @ Vt
    return T


def _check_psi(psi_rad) -> np.ndarray:
    psi = np.asarray(psi_rad, dtype=float)
    if psi.ndim != 1 or psi.size == 0 or not np.all(np.isfinite(psi)):
        raise ValueError(f"psi_rad must be a non-empty finite array of shape (M,), got shape {psi.shape}")
    return psi


def _check_chunk(chunk_size: int) -> int:
    if int(chunk_size) < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size}")
    return int(chunk_size)


def _check_limits(lower_rad, upper_rad, margin_rad: float, n: int):
    lo = np.asarray(lower_rad, dtype=float)
    hi = np.asarray(upper_rad, dtype=float)
    if lo.shape != (n,) or hi.shape != (n,):
        raise ValueError(f"lower_rad and upper_rad must have shape ({n},), got {lo.shape} and {hi.shape}")
    margin = float(margin_rad)
    if not np.isfinite(margin) or margin < 0.0:
        raise ValueError(f"margin_rad must be finite and >= 0, got {margin_rad}")
    narrow = np.flatnonzero(hi - lo < 2.0 * margin)
    if narrow.size:
        raise ValueError(f"joint {narrow[0] + 1}: upper_rad - lower_rad is below 2 * margin_rad")
    return lo, hi, margin


def _wrap(x):
    """Angles (...) wrapped into [-pi, pi]."""
    return x - _TWO_PI * np.round(x / _TWO_PI)


def _joint_margin(theta, mid: float, half: float):
    """Distance (...) [rad] of angles to the limits ``mid ± half``, the angle taken modulo 2 pi."""
    return half - np.abs(_wrap(theta - mid))


def _reach_chunk(arm: SphericalArm, T, psi, mid, half):
    """Best (margin, q) per target of a chunk; margin -inf where no solution exists."""
    q4, sh, wr = arm._angles(T, psi)
    n = q4.shape[0]
    m4 = _joint_margin(q4, mid[3], half[3])  # (n, 2)
    ms = np.minimum(
        np.minimum(_joint_margin(sh[0], mid[0], half[0]), _joint_margin(sh[1], mid[1], half[1])),
        _joint_margin(sh[2], mid[2], half[2]),
    )  # (n, 2, M, 2)
    mw = np.minimum(
        np.minimum(_joint_margin(wr[0], mid[4], half[4]), _joint_margin(wr[1], mid[5], half[5])),
        _joint_margin(wr[2], mid[6], half[6]),
    )
    # max over (shoulder, wrist) of min(m4, ms, mw) = min(m4, max ms, max mw)
    best_s, best_w = np.fmax(ms[0], ms[1]), np.fmax(mw[0], mw[1])
    inner = np.minimum(best_s, best_w)
    total = np.minimum(m4[:, :, None], inner).reshape(n, -1)
    total[np.isnan(total)] = -np.inf
    inner = inner.reshape(n, -1)
    inner[np.isnan(inner)] = -np.inf
    # ties (a psi-independent elbow margin binds): the psi that leaves the other joints most room
    top = total.max(axis=1)
    key = np.where(total >= top[:, None] - 1e-12, inner, -np.inf)
    flat = np.argmax(key, axis=1)
    e, m = np.unravel_index(flat, (2, psi.size))
    rows = np.arange(n)
    s = np.argmax(np.nan_to_num(ms[:, rows, e, m], nan=-np.inf), axis=0)
    w = np.argmax(np.nan_to_num(mw[:, rows, e, m], nan=-np.inf), axis=0)
    q = np.stack(
        [t[s, rows, e, m] for t in sh] + [q4[rows, e]] + [t[w, rows, e, m] for t in wr],
        axis=1,
    )
    return top, mid + _wrap(q - mid)


def _pose_errors(chain: Chain, q: np.ndarray, T: np.ndarray):
    """Position [m] and rotation [rad] errors (N,) of ``fk(q)`` against ``T``."""
    F = fk(chain, q)
    dp = np.linalg.norm(F[:, :3, 3] - T[:, :3, 3], axis=1)
    dR = np.linalg.norm(log_so3(np.swapaxes(T[:, :3, :3], 1, 2) @ F[:, :3, :3]), axis=1)
    return dp, dR


def _result(ok, q, margin, reachable) -> Reachability:
    q = np.where(ok[:, None], q, np.nan)
    margin = np.where(ok, margin, -np.inf)
    reason = np.where(ok, 0, np.where(reachable, 2, 1)).astype(np.int8)
    return Reachability(ok=ok, q_rad=q, margin_rad=margin, reason=reason)


def reachability(
    arm: SphericalArm,
    T_base_flange,
    lower_rad,
    upper_rad,
    margin_rad: float = 0.0,
    n_psi: int = 72,
    chunk_size: int = 512,
    n_threads: int | None = None,
) -> Reachability:
    """Exact reachability of flange poses (N, 4, 4) within ``[lower + margin, upper - margin]`` (7,) [rad].

    Sweeps ``n_psi`` elbow angles evenly over the circle and all 8 branches;
    keeps, per pose, the solution with the most margin. A pose is out of
    reach (reason 1) when no branch solves it at any psi, e.g. the wrist
    point is too far from or too close to the shoulder (``arm.reach_m``);
    joint limits (reason 2) when solutions exist but none on the psi grid
    keeps the margin. Chunks of ``chunk_size`` poses run on ``n_threads``
    threads (default: the CPUs available, at most 4); results do not depend on either.
    """
    T = _check_poses(T_base_flange)
    lo, hi, margin = _check_limits(lower_rad, upper_rad, margin_rad, 7)
    if int(n_psi) < 1:
        raise ValueError(f"n_psi must be a positive integer, got {n_psi}")
    psi = np.linspace(-np.pi, np.pi, int(n_psi), endpoint=False)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    step = _check_chunk(chunk_size)
    slices = [slice(k, k + step) for k in range(0, T.shape[0], step)]
    if n_threads is None:
        n_threads = min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    work = lambda sl: _reach_chunk(arm, T[sl], psi, mid, half)  # noqa: E731
    if n_threads > 1 and len(slices) > 1:
        with ThreadPoolExecutor(n_threads) as pool:
            parts = list(pool.map(work, slices))
    else:
        parts = [work(sl) for sl in slices]
    best = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0)
    q = np.concatenate([p[1] for p in parts]) if parts else np.zeros((0, 7))
    reachable = np.isfinite(best)
    if np.any(reachable):
        dp, dR = _pose_errors(arm.chain, q[reachable], T[reachable])
        worst = int(np.argmax(np.maximum(dp, dR)))
        if max(dp[worst], dR[worst]) > _SOLUTION_TOL:
            row = int(np.flatnonzero(reachable)[worst])
            raise SolverError(
                f"closed-form IK of pose {row} misses it by {dp[worst]:.2e} m / {dR[worst]:.2e} rad "
                "(a bug: please report the pose)"
            )
    ok = reachable & (best >= margin)
    return _result(ok, q, best, reachable)


def numeric_reachability(
    chain: Chain,
    T_base_flange,
    lower_rad,
    upper_rad,
    margin_rad: float = 0.0,
    n_seeds: int = 8,
    seed: int = 0,
) -> Reachability:
    """Reachability of flange poses (N, 4, 4) by bounded least squares from random seeds.

    The generic fallback for any chain: ``scipy.optimize.least_squares``
    (trf) within ``[lower + margin, upper - margin]`` (n_joints,) [rad] from
    ``n_seeds`` uniform seeds, with the analytic Jacobian of
    :func:`~optcal.forward_kinematics.fk_jacobian`; a seed succeeds when the
    position error is below 1e-6 m and the rotation error below 1e-6 rad.
    The best margin among successes is kept. When none succeeds, the same
    seeds are run without limits: success there gives reason 2 (joint
    limits), failure reason 1 (out of reach) -- as far as the seeds found.
    """
    from scipy.optimize import least_squares

    T = _check_poses(T_base_flange)
    n = chain.n_joints
    lo, hi, margin = _check_limits(lower_rad, upper_rad, margin_rad, n)
    if int(n_seeds) < 1:
        raise ValueError(f"n_seeds must be a positive integer, got {n_seeds}")
    rng = np.random.default_rng(seed)
    b_lo, b_hi = lo + margin, hi - margin
    # least_squares needs lo < hi strictly; a zero-width box pins that joint
    b_hi = np.where(b_hi > b_lo, b_hi, b_lo + 1e-12)
    N = T.shape[0]
    ok = np.zeros(N, bool)
    reachable = np.zeros(N, bool)
    q_best = np.full((N, n), np.nan)
    m_best = np.full(N, -np.inf)
    for i in range(N):
        R_t, p_t = T[i, :3, :3], T[i, :3, 3]

        def residual(x, R_t=R_t, p_t=p_t):
            F = fk(chain, x[None])[0]
            return np.concatenate([R_t.T @ (F[:3, 3] - p_t), log_so3(R_t.T @ F[:3, :3])])

        def jacobian(x, R_t=R_t):
            F, J = fk_jacobian(chain, x[None])
            R_err = R_t.T @ F[0, :3, :3]
            Jr_inv = right_jacobian_inv_so3(log_so3(R_err))
            return np.vstack([R_err @ J[0, :3], Jr_inv @ J[0, 3:]])

        def converged(x):
            r = residual(x)
            return np.linalg.norm(r[:3]) < 1e-6 and np.linalg.norm(r[3:]) < 1e-6

        seeds = rng.uniform(b_lo, b_hi, size=(int(n_seeds), n))
        for x0 in seeds:
            sol = least_squares(
                residual, x0, jac=jacobian, bounds=(b_lo, b_hi), method="trf",
                ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=100,
            )  # fmt: skip
            if converged(sol.x):
                m = float(np.min(np.minimum(sol.x - lo, hi - sol.x)))
                if m > m_best[i]:
                    m_best[i], q_best[i] = m, sol.x
                ok[i] = reachable[i] = True
        if not ok[i]:
            for x0 in seeds:
                sol = least_squares(
                    residual, x0, jac=jacobian, method="trf", ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=100
                )
                if converged(sol.x):
                    reachable[i] = True
                    break
    return _result(ok, q_best, m_best, reachable)


_CLOSED_FORM_KEYS = {"n_psi", "chunk_size", "n_threads"}
_NUMERIC_KEYS = {"n_seeds", "seed"}


def measurer_reachability(
    chain: Chain, T_base_flange, lower_rad, upper_rad, margin_rad: float = 0.0, **kw
) -> tuple[Reachability, str]:
    """Reachability by the best method the measurer's chain allows, and that method's name.

    Closed form (:func:`reachability`) when :meth:`SphericalArm.from_chain`
    accepts the chain, else :func:`numeric_reachability`. Keywords of either
    (``n_psi``, ``chunk_size``, ``n_threads``; ``n_seeds``, ``seed``) are
    passed to the one used.
    """
    unknown = set(kw) - _CLOSED_FORM_KEYS - _NUMERIC_KEYS
    if unknown:
        raise TypeError(
            f"unknown keyword(s) {', '.join(sorted(unknown))}; valid: "
            f"{', '.join(sorted(_CLOSED_FORM_KEYS | _NUMERIC_KEYS))}"
        )
    try:
        arm = SphericalArm.from_chain(chain)
    except ModelError:
        opts = {k: v for k, v in kw.items() if k in _NUMERIC_KEYS}
        return numeric_reachability(
            chain, T_base_flange, lower_rad, upper_rad, margin_rad, **opts
        ), NUMERIC_METHOD
    opts = {k: v for k, v in kw.items() if k in _CLOSED_FORM_KEYS}
    return reachability(arm, T_base_flange, lower_rad, upper_rad, margin_rad, **opts), CLOSED_FORM_METHOD
