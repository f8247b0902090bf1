"""The two-step's estimating equations term by term: psi, its derivatives in the noise and in the parameters.

With (per pose ``i``, in the base frame) ``p_r``, ``R_r`` the model's tool
position and rotation, ``p_d`` the measured position, ``dp = p_d - p_r``,
``P = R_r^T R_d`` and ``J_pos`` the tool position's Jacobian in the offsets
(:mod:`.two_step_equations` for where they come from)::

    psi = [sum dp; sum p_r x dp; sum R_r^T dp; vee(skew(mean P)); sum J_pos^T dp]

Its derivative in a parameter moves ``dp`` (through ``p_d`` for the base,
``p_r`` for the tool and the offsets), ``R_r`` by a left increment ``[a]x R_r``
(tool rotation, offsets), ``P`` by ``-[c]x P`` and ``J_pos``: base
``(rho, phi)``: ``d p_d = -Exp(phi)^T d rho + [p_d]x Jr(phi) d phi``,
``dP = -[R_r^T Jr(phi) d phi]x P``; tool: ``d p_r = R_bf R_ft0 d rho``,
``d J_pos,j = w_j x d p_r``, ``a = R_r Jr(phi) d phi``; offset ``k``:
``d p_r = J_pos,k``, ``a = w_k`` and ``d J_pos,j = w_k x J_pos,j`` where joint
``k`` comes before joint ``j`` in the chain, else ``w_j x J_pos,k`` (``w`` the
joints' axes in the base frame, zero for a prismatic joint). Tests hold it
equal to central differences of ``psi``.

Batched over sessions ``S``; ``q_rad`` (S, N, n_joints), where given, gives
each session its own joint readings.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.identification.identification_problem import IdentificationProblem
from optcal.kinematics.forward_kinematics import fk_jacobian
from optcal.kinematics.rigid_motion import exp_so3, matmul3, right_jacobian_so3, skew

__all__ = ["EstimatingTerms", "frames", "joint_readings", "limb_kinematics", "vee_skew_part"]


def vee_skew_part(M: np.ndarray) -> np.ndarray:
    """``vee(M - M^T)`` (..., 3) of (..., 3, 3)."""
    return np.stack(
        [M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1
    )


def joint_readings(problem: IdentificationProblem, S: int, q_rad: npt.ArrayLike | None = None) -> np.ndarray:
    """Each session's joint readings (S, N, n_joints) [rad]: its own, or the problem's shared."""
    q = problem.q_rad if q_rad is None else np.asarray(q_rad, dtype=float)
    return np.broadcast_to(q, (S,) + problem.q_rad.shape)


def limb_kinematics(
    problem: IdentificationProblem, X: np.ndarray, q_rad: npt.ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Limb FK and tip Jacobians at the offsets of ``X`` (S, n): (S N, 4, 4), (S N, 6, n_joints)."""
    reg, chain = problem.parameters, problem.chain
    off = reg.group_indices("offset")
    joints = [chain.joint_names.index(reg[i].joint) for i in off]
    t = joint_readings(problem, X.shape[0], q_rad).copy()
    t[:, :, joints] += X[:, None, off]
    return fk_jacobian(chain, t.reshape(X.shape[0] * problem.n_poses, -1))


def cross3(a: np.ndarray, b: np.ndarray, axis: int = 2) -> np.ndarray:
    """``np.cross(a, b, axis=axis)`` of two broadcastable arrays of one rank whose ``axis`` has
    length 3, written out (the same products and differences, in the same order, without its copies)."""
    lead = (slice(None),) * (axis % a.ndim)
    a0, a1, a2 = (a[lead + (i,)] for i in range(3))
    b0, b1, b2 = (b[lead + (i,)] for i in range(3))
    first = a1 * b2 - a2 * b1
    out = np.empty(first.shape[: len(lead)] + (3,) + first.shape[len(lead) :])
    out[lead + (0,)] = first
    out[lead + (1,)] = a2 * b0 - a0 * b2
    out[lead + (2,)] = a0 * b1 - a1 * b0
    return out


def _times(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R @ v`` (..., 3) for (..., 3, 3) and (..., 3), as broadcast products."""
    return R[..., 0] * v[..., 0, None] + R[..., 1] * v[..., 1, None] + R[..., 2] * v[..., 2, None]


def _transposed_times(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R^T @ v`` (..., 3) for (..., 3, 3) and (..., 3)."""
    return R[..., 0, :] * v[..., 0, None] + R[..., 1, :] * v[..., 1, None] + R[..., 2, :] * v[..., 2, None]


def _frame(T0: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``T0 · E(rho, phi)`` of ``v = (rho, phi)`` (S, 6): rotation (S, 3, 3), position (S, 3), ``Exp(phi)``."""
    E = exp_so3(v[:, 3:])
    return matmul3(T0[:3, :3], E), T0[:3, 3] + _times(T0[:3, :3], v[:, :3]), E


def frames(T0: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``T0 · E(rho, phi)`` (S, 4, 4) of a nominal frame ``T0`` (4, 4) and errors ``v = (rho, phi)`` (S, 6) [m, rad]."""
    R, p, _ = _frame(T0, v)
    T = np.zeros((v.shape[0], 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = R, p, 1.0
    return T


def _skew_part_of_times_skew(P: np.ndarray) -> np.ndarray:
    """``G`` (..., 3, 3) with ``vee_skew_part(P [e]x) = G e``: ``tr(P) I - P^T``."""
    return np.trace(P, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - np.swapaxes(P, -1, -2)


class EstimatingTerms:
    """The pieces of ``psi`` at parameters ``X`` (S, n) [SI] and measurements ``T_exp`` (S, N, 4, 4).

    ``kinematics``: the limb's FK and tip Jacobians at ``X`` (:func:`limb_kinematics`), if known.
    """

    def __init__(
        self,
        problem: IdentificationProblem,
        X: np.ndarray,
        T_exp: np.ndarray,
        kinematics: tuple[np.ndarray, np.ndarray] | None = None,
        q_rad: npt.ArrayLike | None = None,
    ) -> None:
        reg, chain = problem.parameters, problem.chain
        off = reg.group_indices("offset")
        self.joints = np.array([chain.joint_names.index(reg[i].joint) for i in off], dtype=int)
        self.problem, self.X = problem, X
        S, N = X.shape[0], problem.n_poses
        T_bf, J_tip = limb_kinematics(problem, X, q_rad) if kinematics is None else kinematics
        T_bf = T_bf.reshape(S, N, 4, 4)
        J_tip = J_tip.reshape(S, N, 6, -1)[..., self.joints]
        R_wb, p_wb, self.E_base = _frame(problem.T_world_base0, X[:, reg.group_indices("base")])
        R_ft, p_ft, _ = _frame(problem.T_foot_tool0, X[:, reg.group_indices("tool")])
        self.R_bf = T_bf[..., :3, :3]  # (S, N, 3, 3)
        self.R_wb_T = np.swapaxes(R_wb, 1, 2)  # (S, 3, 3)
        self.R_r = matmul3(self.R_bf, R_ft[:, None])  # (S, N, 3, 3)
        self.p_r = T_bf[..., :3, 3] + _times(self.R_bf, p_ft[:, None])  # (S, N, 3)
        # the tool origin's velocity in base axes per offset: R_bf (v_tip + w_tip x p_ft)
        v_at_tool = J_tip[..., :3, :] + cross3(J_tip[..., 3:, :], p_ft[:, None, :, None])
        self.J_pos = matmul3(self.R_bf, v_at_tool)  # (S, N, 3, k) [m/rad]
        self._omega_tip = J_tip[..., 3:, :]
        self.p_d = _times(self.R_wb_T[:, None], T_exp[..., :3, 3] - p_wb[:, None])
        self.dp = self.p_d - self.p_r
        R_d = matmul3(self.R_wb_T[:, None], T_exp[..., :3, :3])  # measured rotations, base frame
        self.P = matmul3(np.swapaxes(self.R_r, -1, -2), R_d)  # R_r^T R_d
        self.use_orientation = problem.use_orientation

    def psi(self) -> np.ndarray:
        """(S, 9 [+3] + k) estimating equations."""
        dp = self.dp
        rows = [
            dp.sum(1),
            cross3(self.p_r, dp, axis=-1).sum(1),  # [p_r x]^T^T dp = p_r x dp
            _transposed_times(self.R_r, dp).sum(1),
        ]
        if self.use_orientation:
            rows.append(vee_skew_part(self.P.mean(1)))
        rows.append((self.J_pos * dp[..., None]).sum(axis=(1, 2)))
        return np.concatenate(rows, axis=1)

    def psi_y(self, sigma_position_m: float, sigma_orientation_rad: float) -> np.ndarray:
        """(S, m, N * rows_per_pose) derivative of ``psi`` in the noise (sigma units, pose-major).

        Position noise ``p_measured + sigma e_k`` moves ``dp_i`` by ``sigma R_wb^T e_k``;
        orientation noise ``R_measured Exp(sigma e_k)`` moves ``R_r^T R_d`` by ``sigma P_i [e_k]x``.
        """
        S, N = self.dp.shape[:2]
        B = sigma_position_m * self.R_wb_T[:, None]  # d dp_i / d y_i: (S, 1, 3, 3)
        blocks = [
            np.broadcast_to(B, (S, N, 3, 3)),
            matmul3(skew(self.p_r), B),
            matmul3(np.swapaxes(self.R_r, -1, -2), B),
        ]
        if self.use_orientation:
            blocks.append(np.zeros((S, N, 3, 3)))
        blocks.append(matmul3(np.swapaxes(self.J_pos, -1, -2), B))
        pos = np.concatenate(blocks, axis=2)  # (S, N, m, 3)
        if not self.use_orientation:
            return np.swapaxes(pos, 1, 2).reshape(S, pos.shape[2], N * 3)
        ori = np.zeros_like(pos)
        r = 9
        ori[:, :, r : r + 3, :] = _skew_part_of_times_skew(self.P) * (sigma_orientation_rad / N)
        both = np.concatenate([pos, ori], axis=3)  # (S, N, m, 6): per pose positions then rotations
        return np.swapaxes(both, 1, 2).reshape(S, pos.shape[2], N * 6)

    @property
    def omega(self) -> np.ndarray:
        """(S, N, 3, k): the offsets' joint axes in the base frame (zero for a prismatic joint)."""
        return matmul3(self.R_bf, self._omega_tip)

    def _moves(self, unknowns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per unknown (last axis, K): ``d dp`` (S, N, 3, K), ``d p_r``, the left increment ``a`` of
        ``R_r``, ``c`` with ``dP = -[c]x P``, and ``d J_pos`` (S, N, 3, k, K); each column written
        whole and the columns stacked (strided writes into the last axis cost more), ``d J_pos``'s
        columns written in place (most are zero)."""
        reg = self.problem.parameters
        S, N = self.dp.shape[:2]
        k = self.joints.size
        zero = np.zeros((S, N, 3))
        cols: tuple[list[np.ndarray], ...] = ([], [], [], [])  # ddp, dpr, a, c
        dJ_all = np.zeros((S, N, 3, k, unknowns.size))  # zero but for the tool's position and the offsets
        base, tool, off = (list(reg.group_indices(g)) for g in ("base", "tool", "offset"))
        Jr_base = right_jacobian_so3(self.X[:, base[3:]])
        Jr_tool = right_jacobian_so3(self.X[:, tool[3:]])
        R_bf_ft0 = matmul3(self.R_bf, self.problem.T_foot_tool0[:3, :3])
        omega = self.omega
        for col, u in enumerate(unknowns.tolist()):
            ddp, dpr, a, c, dJ = zero, zero, zero, zero, dJ_all[..., col]
            if u in base and base.index(u) < 3:
                ddp = np.broadcast_to(-self.E_base[:, None, base.index(u), :], (S, N, 3))
            elif u in base:
                w = Jr_base[:, None, :, base.index(u) - 3]
                ddp = cross3(self.p_d, w, axis=-1)
                c = _transposed_times(self.R_r, w)
            elif u in tool and tool.index(u) < 3:
                dpr = R_bf_ft0[..., tool.index(u)]
                dJ[...] = cross3(omega, dpr[..., None])
            elif u in tool:
                w = Jr_tool[:, None, :, tool.index(u) - 3]
                a = _times(self.R_r, w)
                c = np.broadcast_to(w, (S, N, 3))
            else:  # an offset: the tool point moves on its joint, the joints after it turn
                ko = off.index(u)
                dpr = self.J_pos[..., ko]
                a = omega[..., ko]
                c = _transposed_times(self.R_r, omega[..., ko])
                after = self.joints > self.joints[ko]
                dJ[..., after] = cross3(omega[..., ko, None], self.J_pos[..., after])
                dJ[..., ~after] = cross3(omega[..., ~after], self.J_pos[..., ko, None])
            for out, column in zip(cols, (ddp, dpr, a, c), strict=True):
                out.append(column)
        ddp, dpr, a, c = (np.stack(column, axis=-1) for column in cols)
        return ddp - dpr, dpr, a, c, dJ_all

    def psi_x(self, unknowns: npt.ArrayLike) -> np.ndarray:
        """(S, m, len(unknowns)) derivative of ``psi`` in the parameters ``unknowns`` (module docstring)."""
        unknowns = np.asarray(unknowns, dtype=int)
        ddp, dpr, a, c, dJ = self._moves(unknowns)
        dp = self.dp[..., None]
        rows = [
            ddp.sum(1),
            (cross3(dpr, dp) + cross3(self.p_r[..., None], ddp)).sum(1),
            np.einsum("snji,snjk->sik", self.R_r, cross3(dp, a) + ddp),
        ]
        if self.use_orientation:  # vee(skew([c]x P)) = (tr(P) I - P) c
            G = _skew_part_of_times_skew(np.swapaxes(self.P, -1, -2))
            rows.append(-matmul3(G, c).mean(1))
        rows.append(np.einsum("snjak,snj->sak", dJ, self.dp) + np.einsum("snja,snjk->sak", self.J_pos, ddp))
        return np.concatenate(rows, axis=1)
