"""Closed-form reachability of spherical-shoulder, spherical-wrist 7R arms, batched in torch.

The same maths and the same answers as
:func:`optcal.planners.reachability.spherical_arm_ik.reachability` (its ``psi`` grid, branch
order, tie rule and :class:`~optcal.planners.reachability.reachability.Reachability`
result; that one ranks the sweep in float32, so where two grid solutions'
margins are within ~1e-7 rad the two may keep different ones), written from
the equations, for large candidate pools and GPUs; the planner uses it with
``backend="torch"`` (:func:`optcal.planners.reachability.measurer.measurer_reachability`,
:func:`optcal.planners.pool.shared_workspace.shared_workspace`).
Only the public geometry of a :class:`~optcal.planners.reachability.spherical_arm_ik.SphericalArm`
is read (shoulder and wrist points, elbow axis, joint axes at zero)::

    T_base_flange(q) = Rot_S(q1, q2, q3) · Rot_elbow(q4) · Rot_W(q5, q6, q7) · M

For a flange pose the wrist point W is fixed, so ``|SW|`` fixes q4 (two
signs of an acos); the shoulder rotation maps the elbow's SW frame onto the
target's, turned by the elbow angle psi about SW; each spherical group
``Rot(ea, ta) Rot(eb, tb) Rot(ec, tc)`` gives tb from ``ea·R ec`` (two
signs), then ta and tc by one atan2 each. Every entry a group needs is
``k0 + k1 cos psi + k2 sin psi`` with coefficients per pose and elbow sign,
so the sweep is a product with the (3, n_psi) basis.

torch is optional: importing this module without it raises
:class:`optcal.kinematics.torch_kinematics.TorchUnavailableError` with the install hint.
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from optcal.errors import ArgumentError
from optcal.kinematics.forward_kinematics import fk, joint_axes
from optcal.kinematics.torch_import import require_torch
from optcal.kinematics.torch_kinematics import fk_torch
from optcal.planners.reachability.reachability import (
    Reachability,
    check_flange_poses,
    check_joint_limits,
    checked_reachability,
)
from optcal.planners.reachability.spherical_arm_ik import SphericalArm

if TYPE_CHECKING:
    import torch
else:
    torch = require_torch()  # TorchUnavailableError with the install hint when absent

__all__ = ["reachability_torch"]

_EDGE_TOL = 1e-12  # acos arguments this far beyond +-1 still count (as the numpy version)
_LOCK_TOL = 1e-12  # squared off-axis size below which a group's outer angles are coupled
_TIE_TOL = 1e-12  # [rad] totals this close to the best count as ties
_TWO_PI = 2.0 * math.pi
Tensor: TypeAlias = "torch.Tensor"
_Prepared: TypeAlias = "tuple[Tensor, Tensor, Tensor, Tensor, Tensor]"  # q4, frames, R_G, coefficients


def _unit_np(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _perp_basis(e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit x, y with ``x × y = e`` (the same first vector as the numpy version)."""
    h = np.eye(3)[np.argmin(np.abs(e))]
    x = _unit_np(h - (h @ e) * e)
    return x, np.cross(e, x)


@dataclass(frozen=True, eq=False)
class _Group:
    """Constants to split ``R = Rot(ea, ta) Rot(eb, tb) Rot(ec, tc)`` (axes in base, zero config).

    ``left`` (ea, xa, ya) and ``right`` (ec, xc, yc): the five entries
    ``g = ea·R ec``, ``u = (xa, ya)·R ec``, ``w = (xc, yc)·R^T ea``.
    ``g = k0 + rho cos(tb - phi)``; ``v`` (2, 3) and ``z`` (2, 3): the
    (x, y) components of ``Rot(eb, tb) ec`` and ``Rot(eb, -tb) ea`` as
    ``[constant, cos tb, sin tb]``.
    """

    axes: np.ndarray  # (3, 3) ea, eb, ec
    left: np.ndarray
    right: np.ndarray
    k0: float
    rho: float
    phi: float
    v: np.ndarray
    z: np.ndarray
    euler: bool  # ec = +-ea, eb perpendicular (z-y-z like): only the sin tb parts of v and z remain

    @classmethod
    def build(cls, ea: np.ndarray, eb: np.ndarray, ec: np.ndarray) -> _Group:
        xa, ya = _perp_basis(ea)
        xc, yc = _perp_basis(ec)
        k0 = float((ea @ eb) * (eb @ ec))
        a, b = ea @ ec - k0, ea @ np.cross(eb, ec)
        rho, phi = float(np.hypot(a, b)), float(np.arctan2(b, a))
        phi = 0.0 if abs(phi) < 1e-15 else phi
        par_c, par_a = (eb @ ec) * eb, (ea @ eb) * eb
        v = np.stack([par_c, ec - par_c, np.cross(eb, ec)]) @ np.stack([xa, ya]).T  # (3, 2)
        z = np.stack([par_a, ea - par_a, np.cross(ea, eb)]) @ np.stack([xc, yc]).T
        euler = max(np.abs(v[:2]).max(), np.abs(z[:2]).max()) < 1e-12 and phi in (0.0, float(np.pi))
        return cls(
            np.stack([ea, eb, ec]),
            np.stack([ea, xa, ya]),
            np.stack([ec, xc, yc]),
            k0,
            rho,
            phi,
            v.T,
            z.T,
            bool(euler),
        )

    def angles(self, vals: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """``(ta, tb, tc)`` each (2, ...) [rad] in [-pi, pi], one per sign of tb, and ``locked`` (...).

        ``vals`` (5, ...) = (g, u_x, u_y, w_x, w_y). NaN where the group
        cannot make the rotation; ``locked``: the outer angles are coupled
        (tc to be refined from the whole rotation).
        """
        g, ux, uy, wx, wy = vals
        uu = ux * ux + uy * uy
        ww = wx * wx + wy * wy
        # 1 -+ g from the off-axis parts: acos(g) loses half the digits near g = +-1
        one_m_g = torch.where(g > 0.0, uu / (1.0 + g.abs()), 1.0 - g)
        one_p_g = torch.where(g < 0.0, uu / (1.0 + g.abs()), 1.0 + g)
        x = (g - self.k0) / self.rho
        prod = ((self.k0 + self.rho - 1.0) + one_m_g) * ((self.rho - self.k0 - 1.0) + one_p_g)
        prod = prod / (self.rho * self.rho)
        prod = torch.where(prod < -_EDGE_TOL, torch.nan, prod)
        sd = torch.sqrt(prod.clamp(min=0.0))
        delta = torch.atan2(sd, x)
        tb = torch.stack([delta, -delta])
        if self.phi != 0.0:
            tb = _wrap(tb + self.phi)
        locked = torch.minimum(uu, ww) < _LOCK_TOL
        v, z = self.v, self.z
        if self.euler:
            # v and z are sin(tb) times constants: one atan2 per outer angle, the other sign of tb
            # (sin tb of the other sign) turns it by pi
            a0 = torch.atan2(v[0, 2] * uy - v[1, 2] * ux, v[0, 2] * ux + v[1, 2] * uy)
            c0 = torch.atan2(wx * z[1, 2] - wy * z[0, 2], wx * z[0, 2] + wy * z[1, 2])
            ta = torch.stack([a0, a0 - torch.copysign(torch.full_like(a0, math.pi), a0)])
            tc = torch.stack([c0, c0 - torch.copysign(torch.full_like(c0, math.pi), c0)])
            if self.phi != 0.0:  # phi = pi: sin(tb) < 0 on the + sign
                ta, tc = ta.flip(0), tc.flip(0)
            return ta, tb, tc, locked
        cphi, sphi = math.cos(self.phi), math.sin(self.phi)
        sd2 = torch.stack([sd, -sd])
        cos_tb = cphi * x - sphi * sd2  # cos(phi +- delta), with cos delta = x, sin delta = sd
        sin_tb = sphi * x + cphi * sd2
        vx = v[0, 0] + v[0, 1] * cos_tb + v[0, 2] * sin_tb
        vy = v[1, 0] + v[1, 1] * cos_tb + v[1, 2] * sin_tb
        ta = torch.atan2(vx * uy - vy * ux, vx * ux + vy * uy)  # Rot(ea, ta) v = u
        zx = z[0, 0] + z[0, 1] * cos_tb + z[0, 2] * sin_tb
        zy = z[1, 0] + z[1, 1] * cos_tb + z[1, 2] * sin_tb
        tc = torch.atan2(wx * zy - wy * zx, wx * zx + wy * zy)  # Rot(ec, tc) w = z
        return ta, tb, tc, locked

    def refine_last(self, R: Tensor, ta: Tensor, tb: Tensor, axes_t: Tensor) -> Tensor:
        """tc (K,) from the rest ``Rot(eb, tb)^T Rot(ea, ta)^T R`` (R (K, 3, 3)): exact in a lock."""
        Q = _rotations(axes_t[1], tb).transpose(1, 2) @ _rotations(axes_t[0], ta).transpose(1, 2) @ R
        vee = 0.5 * torch.stack(
            [Q[:, 2, 1] - Q[:, 1, 2], Q[:, 0, 2] - Q[:, 2, 0], Q[:, 1, 0] - Q[:, 0, 1]], 1
        )
        return torch.atan2(vee @ axes_t[2], 0.5 * (Q.diagonal(dim1=1, dim2=2).sum(-1) - 1.0))


class _TorchArm:
    """The arm's constants as tensors of one dtype on one device."""

    def __init__(self, arm: SphericalArm, device: str | torch.device) -> None:
        f64 = torch.float64
        self.device = torch.device(device)
        chain = arm.chain
        zero = np.zeros((1, chain.n_joints))
        axes = joint_axes(chain, zero)[1][0]
        M = fk(chain, zero)[0]
        S, W, o4, a4 = arm.shoulder_m, arm.wrist_m, arm.elbow_origin_m, arm.elbow_axis
        p, r = S - o4, W - o4
        r_perp = r - (r @ a4) * a4
        alpha, beta = p @ r_perp, p @ np.cross(a4, r)
        # |SW|^2 = d0 - 2 rho4 cos(q4 - phi4)
        self.d0 = float(r @ r + p @ p - 2.0 * (p @ a4) * (r @ a4))
        self.rho4 = float(np.hypot(alpha, beta))
        self.phi4 = float(np.arctan2(beta, alpha))

        def t(a: np.ndarray) -> Tensor:
            return torch.as_tensor(np.asarray(a, dtype=float), dtype=f64, device=self.device)

        self.axes = t(axes)
        self.S, self.p, self.r, self.a4 = t(S), t(p), t(r), t(a4)
        self.wrist_in_flange = t(arm.wrist_in_flange_m)
        self.R_zero = t(M[:3, :3])
        self.a4_normal = t(_perp_basis(a4)[0])
        self.shoulder = _Group.build(*axes[:3])
        self.wrist = _Group.build(*axes[4:])
        self.sh_left, self.sh_right = t(self.shoulder.left), t(self.shoulder.right)
        self.wr_left, self.wr_right = t(self.wrist.left), t(self.wrist.right)
        self.sh_axes, self.wr_axes = t(self.shoulder.axes), t(self.wrist.axes)

    # -- per pose ------------------------------------------------------------------------------
    def prepare(self, T: Tensor) -> _Prepared:
        """psi-independent data of poses T (n, 4, 4): q4 (n, 2), frames, R_G, coefficients (n, 2, 10, 3)."""
        v0 = T[:, :3, 3] + T[:, :3, :3] @ self.wrist_in_flange - self.S
        x4 = (self.d0 - (v0 * v0).sum(1)) / (2.0 * self.rho4)
        x4 = torch.where(x4.abs() > 1.0 + _EDGE_TOL, torch.nan, x4)
        delta4 = torch.acos(x4.clamp(-1.0, 1.0))
        q4 = _wrap(torch.stack([self.phi4 + delta4, self.phi4 - delta4], 1))
        R_G = T[:, :3, :3] @ self.R_zero.T
        # target SW frame; psi = 0 puts the elbow normal along SW x axis 1 (axis 2 where SW is along axis 1)
        u0 = _unit(v0)
        n0 = torch.linalg.cross(u0, self.axes[0].expand_as(u0))
        n0_alt = torch.linalg.cross(u0, self.axes[1].expand_as(u0))
        n0 = _unit(torch.where(n0.norm(dim=1, keepdim=True) > 1e-3, n0, n0_alt))
        b0 = torch.linalg.cross(u0, n0)
        # the elbow's SW frame in the zero-config shoulder, per elbow sign (n, 2, 3)
        u3 = _unit(_rodrigues(self.a4, q4, self.r) - self.p)
        n3 = self.a4 - (u3 @ self.a4)[..., None] * u3
        size = n3.norm(dim=-1, keepdim=True)
        fallback = _unit(torch.linalg.cross(u3, self.a4_normal.expand_as(u3)))  # axis 4 along SW
        n3 = torch.where(size > 1e-6, n3 / size.clamp(min=1e-300), fallback)
        b3 = torch.linalg.cross(u3, n3)
        f0 = torch.stack([u0, n0, b0], 1)  # (n, 3 frame vectors, 3)
        f3 = torch.stack([u3, n3, b3], 2)  # (n, 2, 3, 3)
        rows, cols = [0, 1, 2, 0, 0], [0, 0, 0, 1, 2]  # entries (ea,ec) (xa,ec) (ya,ec) (ea,xc) (ea,yc)
        # l^T R_s r = (l.u0)(u3.r) + cos psi [(l.n0)(n3.r) + (l.b0)(b3.r)] + sin psi [(l.b0)(n3.r) - (l.n0)(b3.r)]
        L = (f0 @ self.sh_left.T)[:, None, :, rows]  # (n, 1, 3 frame, 5)
        Rr = (f3 @ self.sh_right.T)[..., cols]  # (n, 2, 3 frame, 5)
        shoulder = _coefficients(L, Rr)
        # wrist: l^T (R4^T R_s^T R_G) r = (R_G r)^T R_s (R4 l)
        R4_t_f3 = _rodrigues(self.a4, -q4[:, :, None], f3)  # (n, 2, 3, 3): R4^T u3, R4^T n3, R4^T b3
        Lw = (torch.einsum("nji,nfj->nfi", R_G, f0) @ self.wr_right.T)[:, None, :, cols]
        Rw = (R4_t_f3 @ self.wr_left.T)[..., rows]
        wrist = _coefficients(Lw, Rw)
        return q4, f0, f3, R_G, torch.cat([shoulder, wrist], 2)

    # -- over the sweep ---------------------------------------------------------------------------
    def angles(self, prep: _Prepared, psi: Tensor) -> tuple[Tensor, list[Tensor], list[Tensor]]:
        """q4 (n, 2); shoulder and wrist angles 3 x (2 [own sign], n, 2 [elbow], M) [rad], locks refined."""
        q4, f0, f3, R_G, coef = prep
        basis = torch.stack([torch.ones_like(psi), torch.cos(psi), torch.sin(psi)])  # (3, M)
        vals = (coef @ basis).permute(2, 0, 1, 3)  # (10, n, 2, M)
        *sh, s_lock = self.shoulder.angles(vals[:5])
        *wr, w_lock = self.wrist.angles(vals[5:])
        for group, (ta, tb, tc), lock, is_wrist in (
            (self.shoulder, sh, s_lock, False),
            (self.wrist, wr, w_lock, True),
        ):
            idx = torch.nonzero(lock, as_tuple=True)
            if idx[0].numel() == 0:
                continue
            n, e, m = idx
            c, s = torch.cos(psi[m])[:, None, None], torch.sin(psi[m])[:, None, None]
            u0, n0, b0 = (f0[n, k][:, :, None] for k in range(3))
            u3, n3, b3 = (f3[n, e, k][:, None, :] for k in range(3))
            R = u0 * u3 + c * (n0 * n3 + b0 * b3) + s * (b0 * n3 - n0 * b3)  # R_s (K, 3, 3)
            if is_wrist:  # R_w = R4^T R_s^T R_G
                R = _rotations(self.a4, q4[n, e]).transpose(1, 2) @ R.transpose(1, 2) @ R_G[n]
            axes_t = self.wr_axes if is_wrist else self.sh_axes
            for b in range(2):
                tc[b][idx] = group.refine_last(R, ta[b][idx], tb[b][idx], axes_t)
        return q4, sh, wr


def _coefficients(L: Tensor, Rr: Tensor) -> Tensor:
    """(n, 2, 5, 3): ``[k0, k1, k2]`` of each entry from the frame projections (n, ., 3, 5)."""
    k0 = L[:, :, 0] * Rr[:, :, 0]
    k1 = L[:, :, 1] * Rr[:, :, 1] + L[:, :, 2] * Rr[:, :, 2]
    k2 = L[:, :, 2] * Rr[:, :, 1] - L[:, :, 1] * Rr[:, :, 2]
    return torch.stack([k0, k1, k2], -1)


def _unit(v: Tensor) -> Tensor:
    return v / v.norm(dim=-1, keepdim=True)


def _wrap(x: Tensor) -> Tensor:
    """Angles (...) wrapped into [-pi, pi]."""
    return x - _TWO_PI * torch.round(x / _TWO_PI)


def _rodrigues(axis: Tensor, angle: Tensor, v: Tensor) -> Tensor:
    """``Rot(axis, angle) v`` for a unit axis (3,), angles (...) and vectors (..., 3)."""
    c, s = torch.cos(angle)[..., None], torch.sin(angle)[..., None]
    par = (v @ axis)[..., None] * axis
    return par + c * (v - par) + s * torch.linalg.cross(axis.expand_as(v), v)


def _rotations(axis: Tensor, angle: Tensor) -> Tensor:
    """Rotation matrices (K, 3, 3) about a unit axis (3,) by angles (K,)."""
    eye = torch.eye(3, dtype=axis.dtype, device=axis.device)
    return _rodrigues(axis, angle[:, None], eye[None].expand(angle.shape[0], 3, 3)).transpose(1, 2)


def _margin(theta: Tensor, mid: float, half: float) -> Tensor:
    """Distance (...) [rad] of angles in [-pi, pi] to the limits ``mid ± half``, modulo 2 pi."""
    return half - (theta if mid == 0.0 else _wrap(theta - mid)).abs()


def _group_margins(angles: Sequence[Tensor], mid: np.ndarray, half: np.ndarray, first: int) -> Tensor:
    """Least margin (2, ...) of a group's three joints, per sign of its middle angle; -inf: no solution."""
    m = _margin(angles[0], float(mid[first]), float(half[first]))
    for k in (1, 2):
        m = torch.minimum(m, _margin(angles[k], float(mid[first + k]), float(half[first + k])))
    return torch.nan_to_num(m, nan=-math.inf)


def _best(
    tarm: _TorchArm, prep: _Prepared, psi: Tensor, mid: np.ndarray, half: np.ndarray
) -> tuple[Tensor, Tensor, Tensor]:
    """Per pose of a chunk: the best total margin (n,) over the sweep (-inf: out of reach), and
    the winning solution (n, 7) [rad] (nearest the middle of the limits modulo 2 pi) with its margin (n,).
    """
    q4, sh, wr = tarm.angles(prep, psi)
    n = q4.shape[0]
    m4 = torch.nan_to_num(_margin(q4, float(mid[3]), float(half[3])), nan=-math.inf)  # (n, 2)
    ms = _group_margins(sh, mid, half, 0)  # (2, n, 2, M)
    mw = _group_margins(wr, mid, half, 4)
    ms_best, s_arg = ms.max(0)
    mw_best, w_arg = mw.max(0)
    inner = torch.minimum(ms_best, mw_best)
    total = torch.minimum(m4[:, :, None], inner).reshape(n, -1)
    inner = inner.reshape(n, -1)
    top = total.max(1).values
    # ties (a psi-independent elbow margin binds): the psi that leaves the other joints most room
    inner = torch.where(total >= top[:, None] - _TIE_TOL, inner, -math.inf)
    flat = inner.argmax(1)
    e, m = flat // psi.numel(), flat % psi.numel()
    rows = torch.arange(n, device=psi.device)
    s, w = s_arg[rows, e, m], w_arg[rows, e, m]
    q = torch.stack(
        [sh[k][s, rows, e, m] for k in range(3)] + [q4[rows, e]] + [wr[k][w, rows, e, m] for k in range(3)], 1
    )
    mid_t, half_t = torch.as_tensor(mid, device=q.device), torch.as_tensor(half, device=q.device)
    q = mid_t + _wrap(q - mid_t)
    return top, q, (half_t - (q - mid_t).abs()).min(1).values


_CACHE: weakref.WeakKeyDictionary[SphericalArm, dict[str, _TorchArm]] = weakref.WeakKeyDictionary()
_CACHE_LOCK = threading.Lock()


def _torch_arm(arm: SphericalArm, device: str | torch.device) -> _TorchArm:
    key = str(torch.device(device))
    with _CACHE_LOCK:
        per_arm = _CACHE.setdefault(arm, {})
        if key not in per_arm:
            per_arm[key] = _TorchArm(arm, device)
        return per_arm[key]


def reachability_torch(
    arm: SphericalArm, T_base_flange: np.ndarray, lower_rad: np.ndarray, upper_rad: np.ndarray,
    margin_rad: float = 0.0, n_psi: int = 72, chunk_size: int | None = None,
    device: str | torch.device = "cpu",
) -> Reachability:
    """Exact reachability of flange poses (N, 4, 4) within ``[lower + margin, upper - margin]`` (7,) [rad].

    The answers of :func:`optcal.planners.reachability.spherical_arm_ik.reachability` (same
    arguments, same ``psi`` grid of ``n_psi`` elbow angles, all 8 branches,
    the solution with the most margin per pose), computed in float64 torch
    on ``device``, ``chunk_size`` poses at a time (default 1024 on a CPU,
    16384 on a GPU, about 2 GB there; the results do not depend on it).
    Solutions are checked by forward kinematics (SolverError if one misses
    its target by more than 1e-9 m / rad). On a 2-core CPU the numpy version
    is faster (its in-place, threaded sweep); this one is for GPUs.
    """
    T = check_flange_poses(T_base_flange)
    lo, hi, margin = check_joint_limits(lower_rad, upper_rad, margin_rad, 7)
    if int(n_psi) < 1:
        raise ArgumentError("n_psi", f"must be a positive integer, got {n_psi}")
    tarm = _torch_arm(arm, device)
    dev = tarm.device
    if chunk_size is None:
        chunk_size = 1024 if dev.type == "cpu" else 16384
    if int(chunk_size) < 1:
        raise ArgumentError("chunk_size", f"must be a positive integer, got {chunk_size}")
    step = int(chunk_size)
    N = T.shape[0]
    best = np.empty(N)
    q = np.empty((N, 7))
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    with torch.inference_mode():
        psi = torch.as_tensor(np.linspace(-np.pi, np.pi, int(n_psi), endpoint=False), device=dev)
        T_t = torch.as_tensor(T, device=dev)
        for start in range(0, N, step):
            sl = slice(start, start + step)
            top, q_c, m_c = _best(tarm, tarm.prepare(T_t[sl]), psi, mid, half)
            best[sl] = torch.where(torch.isfinite(top), m_c, -math.inf).cpu().numpy()
            q[sl] = q_c.cpu().numpy()
    return checked_reachability(arm.chain, q, T, best, margin, lambda chain, qq: fk_torch(chain, qq, device=dev))
