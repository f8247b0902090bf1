"""A spherical joint group: three revolute axes through one point, solved in closed form.

The shoulder (axes 1-2-3) and the wrist (axes 5-6-7) of a
:class:`optcal.planners.reachability.spherical_arm_ik.SphericalArm` are each a group
``Rot(ea, ta) Rot(eb, tb) Rot(ec, tc)``: ``tb`` from ``ea·R ec`` (two signs of an
acos), then ``ta`` and ``tc`` by one atan2 each; locked where the outer axes
align (the vector algebra they share: :mod:`~optcal.planners.reachability.ik_vectors`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import ModelError
from optcal.planners.reachability.ik_vectors import (
    EDGE_TOL,
    abs_atan2_approx,
    axis_rotations,
    joint_margin,
    orthonormal_frame,
    unit,
    wrap_angle,
)

__all__ = ["MEET_TOL_M", "SphericalGroup", "meeting_point"]

MEET_TOL_M = 1e-9  # axes "meet" when the point is this close to each line


_PARALLEL_TOL = 1e-6  # |a x b| below this: parallel axes


_LOCK_TOL = 1e-12  # squared size of the off-axis part below which a spherical joint is "locked"


def _lock_size(dtype: npt.DTypeLike) -> float:
    """Size of the off-axis part below which a spherical joint counts as locked, for ``dtype``.

    A float32 sweep loses ~1e-7 absolute in that part: its outer angles are
    trusted only above 1e-3 (errors <= 1e-4 rad); below, the element is
    recomputed exactly in float64.
    """
    return _LOCK_TOL**0.5 if np.dtype(dtype) == np.float64 else 1e-3


def _edge_tol(dtype: npt.DTypeLike) -> float:
    return EDGE_TOL if np.dtype(dtype) == np.float64 else 1e-5


def meeting_point(origins: np.ndarray, axes: np.ndarray, names: str) -> np.ndarray:
    """The point nearest to three lines; ModelError unless they meet and are pairwise distinct."""
    for i in range(2):
        if np.linalg.norm(np.cross(axes[i], axes[i + 1])) < _PARALLEL_TOL:
            raise ModelError(f"axes {names[i]} and {names[i + 1]} are parallel: not a spherical joint group")
    P = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]
    point = np.linalg.solve(P.sum(0), np.einsum("kij,kj->i", P, origins))
    miss = np.linalg.norm(np.einsum("kij,kj->ki", P, point - origins), axis=1)
    if miss.max() > MEET_TOL_M:
        raise ModelError(
            f"axes {names[0]}-{names[2]} do not meet in one point "
            f"(closest point misses them by up to {miss.max():.3g} m)"
        )
    return point


def _folds(
    ea: np.ndarray, eb: np.ndarray, ec: np.ndarray, X: np.ndarray, Y: np.ndarray, phi: float
) -> tuple[np.ndarray, np.ndarray]:
    """Off-axis parts of ``Rot(eb, t) ec`` (in X) and ``Rot(eb, -t) ea`` (in Y) at ``t = phi ± delta``.

    Each (2, 3): component k = ``f[k, 0] + f[k, 1] cos(delta) ± f[k, 2] sin(delta)``.
    """
    cphi, sphi = np.cos(phi), np.sin(phi)

    def fold(par: np.ndarray, perp: np.ndarray, side: np.ndarray, basis: np.ndarray) -> np.ndarray:
        V = np.stack([par, perp, side]) @ basis[1:].T  # (3, 2): constant, cos t, sin t
        return np.stack([V[0], V[1] * cphi + V[2] * sphi, V[2] * cphi - V[1] * sphi], axis=1)

    par_c, par_a = (eb @ ec) * eb, (ea @ eb) * eb
    return fold(par_c, ec - par_c, np.cross(eb, ec), X), fold(par_a, ea - par_a, np.cross(ea, eb), Y)


@dataclass(frozen=True, eq=False)
class SphericalGroup:
    """Constants to split ``R = Rot(ea, ta) Rot(eb, tb) Rot(ec, tc)`` (axes in base, zero config).

    ``X`` (rows ea, xa, ya) and ``Y`` (rows ec, xc, yc) are the bases the
    five needed entries of ``X R Y^T`` are taken in: ``g = ea·R ec`` gives tb,
    ``u = R ec`` (off ea) gives ta, ``w = R^T ea`` (off ec) gives tc.
    ``euler``: ec is parallel to ea and eb perpendicular to both (z-y-z like),
    so the off-axis parts of the + branch lie along xa and xc and each outer
    angle is one atan2 for both branches.
    """

    axes: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    k0: float  # g = k0 + rho cos(tb - phi)
    rho: float
    phi: float
    v_fold: np.ndarray
    z_fold: np.ndarray
    euler: bool

    @classmethod
    def build(
        cls, ea: np.ndarray, eb: np.ndarray, ec: np.ndarray, allow_euler: bool = True
    ) -> SphericalGroup:
        X, Y = orthonormal_frame(ea), orthonormal_frame(ec)
        k0 = float((ea @ eb) * (eb @ ec))
        a, b = ea @ ec - k0, ea @ np.cross(eb, ec)
        rho, phi = float(np.hypot(a, b)), float(np.arctan2(b, a))
        phi = 0.0 if abs(phi) < 1e-15 else phi
        v_fold, z_fold = _folds(ea, eb, ec, X, Y, phi)
        euler = allow_euler and max(np.abs(v_fold[:, :2]).max(), np.abs(z_fold[:, :2]).max()) < 1e-12
        if euler:
            xa = unit(v_fold[0, 2] * X[1] + v_fold[1, 2] * X[2])
            xc = unit(z_fold[0, 2] * Y[1] + z_fold[1, 2] * Y[2])
            # Y left-handed (y = xc x ec) so that tc of the + branch is atan2(w_y, w_x)
            X, Y = np.stack([ea, xa, np.cross(ea, xa)]), np.stack([ec, xc, np.cross(xc, ec)])
            v_fold, z_fold = _folds(ea, eb, ec, X, Y, phi)
        return cls(np.stack([ea, eb, ec]), X, Y, k0, rho, phi, v_fold, z_fold, euler)

    def angles(self, vals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Three angles (2, ...) in [-pi, pi], one per sign of the middle one, from the entries (5, ...).

        ``vals`` = (g, u_x, u_y, w_x, w_y). Returns ``(ta, tb, tc, locked)``;
        NaN where the rotation is not of this form. ``locked`` (...) marks
        entries where the outer angles are (nearly) undetermined on their own,
        so that tc must be refined from the whole rotation.
        """
        g, ux, uy, wx, wy = vals
        ta, tb, tc = (np.empty((2, *g.shape)) for _ in range(3))
        if self.euler:
            delta, locked = self._delta(g, ux, uy)
            tb[0] = delta
            for out, (y_, x_) in ((ta, (uy, ux)), (tc, (wy, wx))):  # Y's y axis is flipped
                np.arctan2(y_, x_, out=out[0])
                np.copysign(np.pi, out[0], out=out[1])
                np.subtract(out[0], out[1], out=out[1])
        else:
            uu = ux * ux + uy * uy
            ww = wx * wx + wy * wy
            # 1 -+ x from the off-axis parts: acos(g) loses half the digits near g = +-1
            x = (g - self.k0) / self.rho
            one_m_g = np.where(g > 0.0, uu / (1.0 + np.abs(g)), 1.0 - g)
            one_p_g = np.where(g < 0.0, uu / (1.0 + np.abs(g)), 1.0 + g)
            prod = ((self.k0 + self.rho - 1.0) + one_m_g) * ((self.rho - self.k0 - 1.0) + one_p_g)
            prod /= self.rho * self.rho
            prod[prod < -_edge_tol(prod.dtype)] = np.nan
            sd = np.sqrt(np.maximum(prod, 0.0))
            locked = np.minimum(uu, ww) < _lock_size(uu.dtype) ** 2
            np.arctan2(sd, x, out=tb[0])
        np.negative(tb[0], out=tb[1])
        if self.phi != 0.0:
            tb += self.phi
            tb[:] = wrap_angle(tb)
        if self.euler:
            return ta, tb, tc, locked
        sd = np.stack([sd, -sd])
        f = self.v_fold
        vx = f[0, 0] + f[0, 1] * x + f[0, 2] * sd
        vy = f[1, 0] + f[1, 1] * x + f[1, 2] * sd
        np.arctan2(vx * uy - vy * ux, vx * ux + vy * uy, out=ta)
        f = self.z_fold
        zx = f[0, 0] + f[0, 1] * x + f[0, 2] * sd
        zy = f[1, 0] + f[1, 1] * x + f[1, 2] * sd
        np.arctan2(wx * zy - wy * zx, wx * zx + wy * zy, out=tc)
        return ta, tb, tc, locked

    def best_margin(
        self, vals: np.ndarray, mid: np.ndarray, half: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The better branch's least margin of the three joints (...) [rad] to ``mid ± half`` (3,).

        Same entries as :meth:`angles`; also returns its ``locked`` mask
        (there the margin is only approximate). -inf where neither branch
        makes the rotation; NaN where the entries are NaN. Computed in the
        entries' dtype.
        """
        mid, half = np.asarray(mid).tolist(), np.asarray(half).tolist()  # Python floats keep float32
        if not self.euler:
            ta, tb, tc, locked = self.angles(vals)
            m = joint_margin(ta, mid[0], half[0])
            np.minimum(m, joint_margin(tb, mid[1], half[1]), out=m)
            np.minimum(m, joint_margin(tc, mid[2], half[2]), out=m)
            m[np.isnan(m)] = -np.inf
            return np.maximum(m[0], m[1]), locked
        # Euler form: the - branch turns both outer angles by pi, so |angle - mid| becomes
        # pi - |angle - mid|; the middle angle is phi ± delta
        g, ux, uy, wx, wy = vals
        delta, locked = self._delta(g, ux, uy)
        da, dc = np.arctan2(uy, ux), np.arctan2(wy, wx)
        for d, k in ((da, 0), (dc, 2)):
            if mid[k] != 0.0:
                d[:] = wrap_angle(d - mid[k])
            np.abs(d, out=d)
        plus = np.minimum(half[0] - da, half[2] - dc)
        minus = np.minimum(np.add(da, half[0] - np.pi, out=da), np.add(dc, half[2] - np.pi, out=dc), out=da)
        if self.phi == mid[1]:  # both branches: |tb - mid| = delta
            best = np.maximum(plus, minus, out=plus)
            return np.minimum(best, np.subtract(half[1], delta, out=delta), out=best), locked
        mb = joint_margin(wrap_angle(np.stack([self.phi + delta, self.phi - delta])), mid[1], half[1])
        np.minimum(plus, mb[0], out=plus)
        np.minimum(minus, mb[1], out=minus)
        return np.maximum(plus, minus, out=plus), locked

    def margin_bound(
        self, vals: np.ndarray, mid: np.ndarray, half: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`best_margin` within ``ATAN_APPROX_TOL`` wherever it is not locked, without a libm call.

        Returns ``(margin, locked)``, ``locked`` the very mask :meth:`best_margin` returns (there the
        margin means nothing); NaN where an entry is NaN or an angle's two arguments are 0. Each
        angle is :func:`~.ik_vectors.abs_atan2_approx`'s and the margin is 1-Lipschitz in each,
        hence the tolerance. None outside the Euler form with centred outer limits and the middle
        one at ``phi`` (then only :meth:`best_margin` serves).
        """
        mid, half = np.asarray(mid).tolist(), np.asarray(half).tolist()
        if not (self.euler and mid[0] == 0.0 and mid[2] == 0.0 and self.phi == mid[1]):
            return None
        g, ux, uy, wx, wy = vals
        sd = np.sqrt(ux * ux + uy * uy)
        locked = sd < _lock_size(sd.dtype)
        scale = float(np.hypot(*self.v_fold[:, 2]))
        if scale != 1.0:
            sd /= scale
        x = g if (self.k0 == 0.0 and self.rho == 1.0) else (g - self.k0) / self.rho
        delta, da, dc = abs_atan2_approx(sd, x), abs_atan2_approx(uy, ux), abs_atan2_approx(wy, wx)
        best = np.maximum(
            np.minimum(half[0] - da, half[2] - dc), np.minimum(da + (half[0] - np.pi), dc + (half[2] - np.pi))
        )
        return np.minimum(best, half[1] - delta), locked

    def _delta(self, g: np.ndarray, ux: np.ndarray, uy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Euler form: delta = |tb - phi| (...) in [0, pi] and the locked mask.

        |off-ea part of u| = |off-ea part of v| = |f2| sin(delta): no acos, exact near a lock.
        """
        sd = np.sqrt(ux * ux + uy * uy)  # np.hypot is ~10x slower; no overflow at these sizes
        locked = sd < _lock_size(sd.dtype)
        scale = float(np.hypot(*self.v_fold[:, 2]))
        if scale != 1.0:
            sd /= scale
        x = g if (self.k0 == 0.0 and self.rho == 1.0) else (g - self.k0) / self.rho
        return np.arctan2(sd, x, out=sd), locked

    def refine_last(self, R: np.ndarray, ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
        """tc (K,) from the rest ``Rot(eb, tb)^T Rot(ea, ta)^T R`` (K, 3, 3): exact in a lock."""
        Q = (
            np.swapaxes(axis_rotations(self.axes[1], tb), 1, 2)
            @ np.swapaxes(axis_rotations(self.axes[0], ta), 1, 2)
            @ R
        )
        vee = 0.5 * np.stack([Q[:, 2, 1] - Q[:, 1, 2], Q[:, 0, 2] - Q[:, 2, 0], Q[:, 1, 0] - Q[:, 0, 1]], 1)
        return np.arctan2(vee @ self.axes[2], 0.5 * (np.trace(Q, axis1=1, axis2=2) - 1.0))
