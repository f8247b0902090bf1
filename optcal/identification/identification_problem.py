"""The identification problem: the noise-weighted stacked regression of pose residuals.

Model (DOMAIN.md), for pose i with encoder readings ``q_i``:

    T_world_tool(x) = T_world_base0 · E(rho_b, phi_b) · T_base_foot(q_i + dq) · T_foot_tool0 · E(rho_t, phi_t)

With geometry parameters (``geom.<joint>.*``) each joint's placement in the
chain becomes ``M_k · E_k`` (a small rigid motion in its own axes; a
``length`` error moves it along the link).

With compliance parameters (``compliance.<joint>`` = c_k) the joint angles are
``t = q + dq + C·tau``, ``C = diag(c)``, where ``tau = J_limb^T w`` are the joint
torques of the wrench ``w`` the measurer applies to the tool in pose i
(:mod:`optcal.statics.joint_torque`). ``tau`` is data of the problem: evaluated once at
its *torque point* ``x_tau`` (nominal by default; :meth:`IdentificationProblem.with_torques_at`
re-evaluates it, and calibration iterates it to the estimate), so the model is
linear in c and the compliance columns are exact: ``tau_ik`` times joint k's
offset column.

Residuals per pose, weighted by the noise model:
- position ``(p_model - p_measured) / sigma_position`` in the world (iiwa base) frame [1];
  with several markers on the tool body, one such block per marker k, at
  ``p_k = T_world_tool · (m_k0 + dm_k)`` (``marker.<k>.x/y/z`` = dm_k in the
  tool frame); a marker missing in a pose gives zero rows there;
- orientation ``Log(R_measured^T R_model) / sigma_orientation`` [1] (full-pose data only).
Rows are pose-major: ``[p_0, o_0, p_1, o_1, …]`` (3 or 6 rows per pose; with K
markers ``[p_0^1 … p_0^K, o_0, …]``, 3K or 3K + 3 rows).
Priors add pseudo-observations ``x_k / prior_std_k`` after the data rows.

Several measuring sessions (the limb re-mounted, :mod:`optcal.identification.sessions`) share
the offsets and geometry; each session ``s`` has its own base error
``base.<s>.x … rz`` (and, with ``tool_per_session``, its own ``tool.<s>.*``):
pose i of session s(i) uses ``T_world_base0[s] · E(base.<s>)``. With one
session the names stay ``base.*`` / ``tool.*``.

Built once by :func:`build_problem`; the calibration solvers, the planner and
the scorer all use the same object. Without measurements (a pose list being
planned) the residuals are zero and only the Jacobian is meaningful.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from optcal.errors import ArgumentError
from optcal.identification.parameters import FRAME_COMPONENTS, ParameterRegistry
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk, fk_jacobian, joint_frames
from optcal.kinematics.rigid_motion import (
    adjoint_inverse,
    exp_so3,
    frame_error,
    inverse_transform,
    log_so3,
    right_jacobian_inv_so3,
    right_jacobian_so3,
    skew,
)
from optcal.statics.gravity_torque import gravity_torques, link_masses
from optcal.statics.joint_torque import joint_torques

__all__ = ["POSE_BLOCK", "IdentificationProblem", "NoiseModel", "build_problem", "with_markers"]

POSE_BLOCK = 20_000  # poses per block of the residual evaluation (bounded temporaries)


@dataclass(frozen=True)
class NoiseModel:
    """Measurement noise, 1 sigma per axis.

    Attributes:
        sigma_position_m: [m] per position axis.
        sigma_orientation_rad: [rad] per rotation-vector component.
    """

    sigma_position_m: float
    sigma_orientation_rad: float

    def perturb(self, T_world_tool: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Poses ``T_world_tool`` (..., 4, 4) moved by noise ``y`` (..., 6) or (..., 3) in sigma units.

        Positions along the world axes (``+ sigma_position_m y[:3]``), rotations on the
        right (``R Exp(sigma_orientation_rad y[3:])``): the convention of the residuals.
        """
        T = np.array(T_world_tool, dtype=float, copy=True)
        y = np.asarray(y, dtype=float)
        T[..., :3, 3] += self.sigma_position_m * y[..., :3]
        if y.shape[-1] == 6:
            T[..., :3, :3] = T[..., :3, :3] @ exp_so3(self.sigma_orientation_rad * y[..., 3:])
        return T


class IdentificationProblem:
    """Residuals and analytic Jacobian of one calibration data set.

    Attributes:
        chain: the limb being calibrated.
        parameters: the registry; ``x`` vectors follow its order (SI units).
        q_rad: (N, n_joints) encoder readings [rad].
        T_world_tool_measured: (N, 4, 4) measured tool poses, or None (a plan).
        use_orientation: whether orientation rows are used (6 or 3 rows per pose).
        pose_labels: (N,) names of the poses for messages (default "1" … "N").
        T_world_base0, T_foot_tool0: (4, 4) nominal frames.
        noise: the :class:`NoiseModel` weighting the rows.
        marker_labels: (K,) labels of the tool-body markers (empty: the measured point is
            the tool frame's origin, the single-point model).
        marker_xyz0: (K, 3) nominal marker positions in the tool frame [m].
        p_markers_measured: (N, K, 3) measured marker positions in the world frame [m],
            NaN where a marker is missing in a pose (None: a plan, every marker seen).
        session_names: (S,) the measuring sessions when there are several (empty: one session,
            parameters ``base.*``); ``T_world_base0`` (and ``T_foot_tool0``) may then be
            (S, 4, 4), one nominal per session.
        session_index: (N,) int, each pose's session (index into ``session_names``).
        wrench: (N, 6) ``[fx, fy, fz, mx, my, mz]`` [N, N·m] the measurer applies at the tool
            origin, or None (unloaded); wrench_frame: its axes, ``"world"`` or ``"tool"``.
        torque_point: (n,) parameters at which ``tau_Nm`` is evaluated (None: nominal).
        link_masses: the limb's :class:`~optcal.statics.gravity_torque.LinkMasses` when its own
            gravity torques join ``tau`` (``[model] gravity``), else None.
        tau_Nm: (N, n_joints) joint torques of the wrench [N·m; N for a prismatic joint].
    """

    def __init__(
        self,
        chain: Chain,
        parameters: ParameterRegistry,
        q_rad,
        T_world_base0,
        T_foot_tool0,
        noise: NoiseModel,
        T_world_tool_measured=None,
        use_orientation: bool = True,
        backend: str = "numpy",
        pose_labels=None,
        marker_labels=(),
        marker_xyz0=None,
        p_markers_measured=None,
        session_names=(),
        session_index=None,
        wrench=None,
        wrench_frame: str = "world",
        torque_point=None,
        link_masses=None,
    ):
        self.chain = chain
        self.parameters = parameters
        self.q_rad = np.asarray(q_rad, dtype=float)
        self.T_world_base0 = np.asarray(T_world_base0, dtype=float)
        self.T_foot_tool0 = np.asarray(T_foot_tool0, dtype=float)
        self.noise = noise
        self.T_world_tool_measured = (
            None if T_world_tool_measured is None else np.asarray(T_world_tool_measured, float)
        )
        self.use_orientation = bool(use_orientation)
        self.backend = backend
        n = self.q_rad.shape[0]
        self.pose_labels = tuple(str(i + 1) for i in range(n)) if not pose_labels else tuple(pose_labels)
        if len(self.pose_labels) != n:
            raise ArgumentError("pose_labels must have one label per pose")
        self._offset_idx = parameters.group_indices("offset")
        self._offset_joints = np.array(
            [chain.joint_names.index(parameters[i].joint) for i in self._offset_idx], dtype=int
        )
        self._geom_idx = parameters.group_indices("geom")
        self._geom = []  # per geometry parameter: (joint index, local twist direction (6,) at zero error)
        for i in self._geom_idx:
            p = parameters[i]
            k = chain.joint_names.index(p.joint)
            twist = np.zeros(6)
            if p.component == "length":
                M = chain.placements[k]
                twist[:3] = M[:3, :3].T @ (M[:3, 3] / np.linalg.norm(M[:3, 3]))
            else:
                twist["x y z rx ry rz".split().index(p.component)] = 1.0
            self._geom.append((k, twist))
        self.marker_labels = tuple(str(k) for k in marker_labels)
        K = len(self.marker_labels)
        self.marker_xyz0 = np.zeros((K, 3)) if marker_xyz0 is None else np.asarray(marker_xyz0, float)
        self.p_markers_measured = (
            None if p_markers_measured is None else np.asarray(p_markers_measured, float)
        )
        if K and self.p_markers_measured is not None and self.p_markers_measured.shape != (n, K, 3):
            raise ValueError(f"p_markers_measured must have shape ({n}, {K}, 3)")
        self._marker_idx = np.zeros((K, 3), dtype=int)
        for k, label in enumerate(self.marker_labels):
            self._marker_idx[k] = [parameters.index(f"marker.{label}.{c}") for c in "xyz"]
        if parameters.group_indices("marker").size != 3 * K:
            raise ValueError("the registry's marker parameters must match marker_labels")
        self._comp_idx = parameters.group_indices("compliance")
        self._comp_joints = np.array(
            [chain.joint_names.index(parameters[i].joint) for i in self._comp_idx], dtype=int
        )
        self.wrench = None if wrench is None else np.asarray(wrench, dtype=float)
        if self.wrench is not None and self.wrench.shape != (n, 6):
            raise ArgumentError("wrench", f"must have shape ({n}, 6), got {self.wrench.shape}")
        self.wrench_frame = wrench_frame
        self.torque_point = None if torque_point is None else np.asarray(torque_point, dtype=float)
        self.link_masses = link_masses
        self.tau_Nm = np.zeros((n, chain.n_joints))
        self.session_names = tuple(str(v) for v in session_names)
        S = max(len(self.session_names), 1)
        self.session_index = (
            np.zeros(n, dtype=int) if session_index is None else np.asarray(session_index, dtype=int)
        )
        if self.session_index.shape != (n,) or (n and not 0 <= self.session_index.min() <= self.session_index.max() < S):
            raise ArgumentError(f"session_index must have one session index in [0, {S}) per pose")
        self._base_idx = self._frame_indices("base")
        self._tool_idx = self._frame_indices("tool")
        self._tool_session = self.session_index if len(self._tool_idx) > 1 else np.zeros(n, dtype=int)
        if (self.wrench is not None and np.any(self.wrench)) or link_masses is not None:
            self.tau_Nm = self.applied_torques(self.zero() if torque_point is None else self.torque_point)
        ps = parameters.prior_std()
        self.prior_index = np.flatnonzero(np.isfinite(ps) & (np.nan_to_num(ps) > 0))
        self.prior_std = ps[self.prior_index]

    def _frame_indices(self, group: str) -> np.ndarray:
        """(1 or S, 6) registry indices of a frame group, one row per session that has its own."""
        reg = self.parameters
        idx = reg.group_indices(group)
        sessions = list(dict.fromkeys(reg[i].session for i in idx))
        if sessions == [""] and len(idx) == 6:
            return idx[None, :]
        if self.session_names and sessions == list(self.session_names) and len(idx) == 6 * len(sessions):
            return np.array([[reg.index(f"{group}.{s}.{c}") for c in FRAME_COMPONENTS] for s in sessions])
        raise ArgumentError(
            f"the registry needs the six {group} parameters, once or once per session "
            f"({', '.join(self.session_names) or 'one session'})"
        )

    @property
    def n_sessions(self) -> int:
        """Measuring sessions (1 without a session column)."""
        return max(len(self.session_names), 1)

    @property
    def tool_per_session(self) -> bool:
        return len(self._tool_idx) > 1

    def session_nominal(self, group: str) -> np.ndarray:
        """Nominal frames (S or 1, 4, 4) of ``"base"`` or ``"tool"``, one per row of its parameters."""
        T0 = self.T_world_base0 if group == "base" else self.T_foot_tool0
        rows = len(self._base_idx if group == "base" else self._tool_idx)
        return np.broadcast_to(T0, (rows, 4, 4)) if T0.ndim == 2 else T0

    # ----------------------------------------------------------------- sizes
    @property
    def n_poses(self) -> int:
        return self.q_rad.shape[0]

    @property
    def n_parameters(self) -> int:
        return len(self.parameters)

    @property
    def n_markers(self) -> int:
        """Markers on the tool body (0: the single-point model)."""
        return len(self.marker_labels)

    @property
    def rows_per_pose(self) -> int:
        return 3 * max(self.n_markers, 1) + (3 if self.use_orientation else 0)

    @property
    def n_data_rows(self) -> int:
        return self.n_poses * self.rows_per_pose

    @property
    def marker_seen(self) -> np.ndarray:
        """(N, max(K, 1)) bool: which marker positions were measured in each pose."""
        if not self.n_markers or self.p_markers_measured is None:
            return np.ones((self.n_poses, max(self.n_markers, 1)), bool)
        return np.all(np.isfinite(self.p_markers_measured), axis=2)

    @property
    def n_observed_rows(self) -> int:
        """Data rows that carry a measurement (the zero rows of missing markers excluded)."""
        return int(3 * self.marker_seen.sum() + (3 * self.n_poses if self.use_orientation else 0))

    def marker_xyz(self, x) -> np.ndarray:
        """Marker positions in the tool frame (K, 3) [m] at parameters ``x``."""
        return self.marker_xyz0 + np.asarray(x, dtype=float)[self._marker_idx]

    def predict_markers(self, x) -> np.ndarray:
        """Model marker positions in the world frame (N, K, 3) [m] at parameters ``x``."""
        T = self.predict(x)
        return T[:, None, :3, 3] + np.einsum("nij,kj->nki", T[:, :3, :3], self.marker_xyz(x))

    def zero(self) -> np.ndarray:
        """The nominal parameter vector (all errors and offsets zero)."""
        return np.zeros(self.n_parameters)

    # ------------------------------------------------------------ kinematics
    def joint_angles(self, x, deflected: bool = True) -> np.ndarray:
        """Model joint angles ``t = q + dq + C·tau`` (N, n_joints) [rad] (``deflected=False``:
        ``q + dq``, the configuration the torques are evaluated at)."""
        x = np.asarray(x, dtype=float)
        t = self.q_rad.copy()
        t[:, self._offset_joints] += x[self._offset_idx]
        if deflected and self._comp_idx.size:
            t[:, self._comp_joints] += self.tau_Nm[:, self._comp_joints] * x[self._comp_idx]
        return t

    @property
    def n_loaded(self) -> int:
        """Poses with a non-zero applied wrench."""
        return 0 if self.wrench is None else int(np.count_nonzero(np.any(self.wrench != 0, axis=1)))

    def applied_torques(self, x) -> np.ndarray:
        """Joint torques ``J_limb^T w`` (N, n_joints) [N·m] of the wrench at parameters ``x``
        (undeflected angles, the chain, base and tool at ``x``; zeros when unloaded), plus the
        limb's gravity torques with :attr:`link_masses`."""
        tau = np.zeros((self.n_poses, self.chain.n_joints))
        if self.wrench is None and self.link_masses is None:
            return tau
        T_wb, T_ft = self.frames(x)
        chain, t0 = self.chain_at(x), self.joint_angles(x, deflected=False)
        if self.wrench is not None:
            tau += joint_torques(chain, t0, T_wb, T_ft, self.wrench, self.wrench_frame, self.backend)
        if self.link_masses is not None:
            tau += gravity_torques(chain, t0, T_wb[:3, :3], self.link_masses)
        return tau

    def with_torques_at(self, x) -> IdentificationProblem:
        """The same problem with ``tau`` evaluated at parameters ``x`` (see the module docstring)."""
        return self.replace(torque_point=np.asarray(x, dtype=float).copy())

    def deflection_rad(self, x) -> np.ndarray:
        """Joint deflections ``C·tau`` (N, n_joints) [rad; m for a prismatic joint] at ``x``."""
        return self.joint_angles(x) - self.joint_angles(x, deflected=False)

    def _joint_errors(self, x) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Joint index -> (rho, phi) of its placement error at ``x``."""
        errors: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for i, (k, twist) in zip(self._geom_idx, self._geom, strict=True):
            rho, phi = errors.setdefault(k, (np.zeros(3), np.zeros(3)))
            rho += twist[:3] * x[i]
            phi += twist[3:] * x[i]
        return errors

    def chain_at(self, x) -> Chain:
        """The chain with the geometry errors of ``x`` folded into its joint placements."""
        if not self._geom_idx.size:
            return self.chain
        placements = self.chain.placements.copy()
        for k, (rho, phi) in self._joint_errors(np.asarray(x, dtype=float)).items():
            placements[k] = placements[k] @ frame_error(rho, phi)
        return dataclasses.replace(self.chain, placements=placements)

    def session_frames(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``(T_world_base (S, 4, 4), T_foot_tool (S or 1, 4, 4))`` at parameters ``x``, per session."""
        x = np.asarray(x, dtype=float)
        out = []
        for group, idx in (("base", self._base_idx), ("tool", self._tool_idx)):
            T0 = self.session_nominal(group)
            out.append(np.stack([T0[s] @ frame_error(x[row[:3]], x[row[3:]]) for s, row in enumerate(idx)]))
        return out[0], out[1]

    def frames(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``(T_world_base, T_foot_tool)`` (4, 4) at parameters ``x`` (one session; else
        :meth:`session_frames`)."""
        if self.n_sessions > 1:
            raise ArgumentError(
                f"the problem has {self.n_sessions} sessions ({', '.join(self.session_names)}), one base "
                "frame each: use session_frames(x)"
            )
        T_wb, T_ft = self.session_frames(x)
        return T_wb[0], T_ft[0]

    def pose_frames(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Each pose's ``(T_world_base, T_foot_tool)``: (N, 4, 4), or (4, 4) shared by every pose."""
        T_wb, T_ft = self.session_frames(x)
        return (
            T_wb[0] if len(T_wb) == 1 else T_wb[self.session_index],
            T_ft[0] if len(T_ft) == 1 else T_ft[self._tool_session],
        )

    def predict(self, x) -> np.ndarray:
        """Model tool poses ``T_world_tool`` (N, 4, 4) at parameters ``x``."""
        T_wb, T_ft = self.pose_frames(x)
        return T_wb @ fk(self.chain_at(x), self.joint_angles(x), self.backend) @ T_ft

    def _measured(self, T_model: np.ndarray) -> np.ndarray:
        return T_model if self.T_world_tool_measured is None else self.T_world_tool_measured

    def _stack(self, r_pos: np.ndarray, r_ori: np.ndarray) -> np.ndarray:
        """Pose-major stacking of (N, 3, …) position and orientation blocks."""
        if not self.use_orientation:
            return r_pos.reshape((-1,) + r_pos.shape[2:])
        return np.concatenate([r_pos, r_ori], axis=1).reshape((-1,) + r_pos.shape[2:])

    def pose_errors(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Unweighted errors: position (N, 3) [m] (with K markers (N, 3K), zero where a
        marker is missing: see :attr:`marker_seen`) and orientation (N, 3) [rad].

        Computed in blocks of :data:`POSE_BLOCK` poses (each pose's errors are its own),
        so a large data set's temporaries stay small."""
        if self.n_poses > POSE_BLOCK:
            blocks = range(0, self.n_poses, POSE_BLOCK)
            parts = [self.pose_block(a, a + POSE_BLOCK).pose_errors(x) for a in blocks]
            return np.concatenate([p for p, _ in parts]), np.concatenate([o for _, o in parts])
        T = self.predict(x)
        T_meas = self._measured(T)
        if self.n_markers:
            p = T[:, None, :3, 3] + np.einsum("nij,kj->nki", T[:, :3, :3], self.marker_xyz(x))
            meas = p if self.p_markers_measured is None else self.p_markers_measured
            e_pos = np.where(self.marker_seen[:, :, None], p - np.nan_to_num(meas), 0.0)
            e_pos = e_pos.reshape(self.n_poses, -1)
        else:
            e_pos = T[:, :3, 3] - T_meas[:, :3, 3]
        e_ori = log_so3(np.swapaxes(T_meas[:, :3, :3], 1, 2) @ T[:, :3, :3])
        return e_pos, e_ori

    def data_residual(self, x) -> np.ndarray:
        """Weighted data residuals (N * rows_per_pose,) [1]."""
        e_pos, e_ori = self.pose_errors(x)
        return self._stack(e_pos / self.noise.sigma_position_m, e_ori / self.noise.sigma_orientation_rad)

    def pose_jacobians(self, x) -> np.ndarray:
        """Per-pose blocks of the weighted data Jacobian (N, rows_per_pose, n) [1/SI]."""
        x = np.asarray(x, dtype=float)
        N, n = self.n_poses, self.n_parameters
        T_wb, T_ft = self.pose_frames(x)
        chain = self.chain_at(x)
        t = self.joint_angles(x)
        T_bf, J_tip = fk_jacobian(chain, t, self.backend)
        T_bt = T_bf @ T_ft  # base (corrected) -> tool
        T = T_wb @ T_bt
        # Local twists of the tool frame [v; w] per unit of each parameter: (N, 6, n).
        xi = np.zeros((N, 6, n))
        xi[:, :, self._offset_idx] = adjoint_inverse(T_ft) @ J_tip[:, :, self._offset_joints]
        if self._comp_idx.size:  # d t_k / d c_k = tau_k: joint k's column times its torque
            tau = self.tau_Nm[:, self._comp_joints]
            xi[:, :, self._comp_idx] = (adjoint_inverse(T_ft) @ J_tip[:, :, self._comp_joints]) * tau[:, None, :]
        if self._geom_idx.size:
            # a placement error of joint k is a twist in joint k's frame (after M_k E_k):
            # rho along Exp(phi)^T, phi through Jr(phi), as for the base and tool
            F = joint_frames(chain, t)
            Ad_tool_from_tip = adjoint_inverse(T_ft)
            errors = self._joint_errors(x)
            to_tool = {  # joint k frame -> tool, (N, 6, 6), once per joint
                k: np.swapaxes(adjoint_inverse(inverse_transform(F[:, k]) @ T_bf), 1, 2) @ Ad_tool_from_tip.T
                for k in errors
            }
            for i, (k, twist) in zip(self._geom_idx, self._geom, strict=True):
                phi = errors[k][1]
                local = np.concatenate([exp_so3(phi).T @ twist[:3], right_jacobian_so3(phi) @ twist[3:]])
                xi[:, :, i] = local @ to_tool[k]
        # each session's frame columns act on that session's poses only (zero elsewhere)
        for s, idx in enumerate(self._tool_idx):
            phi_t = x[idx[3:]]
            if len(self._tool_idx) == 1:
                xi[:, :3, idx[:3]] = exp_so3(phi_t).T
                xi[:, 3:, idx[3:]] = right_jacobian_so3(phi_t)
            else:
                rows = np.flatnonzero(self._tool_session == s)
                xi[np.ix_(rows, np.arange(3), idx[:3])] = exp_so3(phi_t).T
                xi[np.ix_(rows, np.arange(3, 6), idx[3:])] = right_jacobian_so3(phi_t)
        Ad_bt = adjoint_inverse(T_bt)
        for s, idx in enumerate(self._base_idx):
            phi_b = x[idx[3:]]
            xi_base = np.zeros((6, 6))
            xi_base[:3, :3] = exp_so3(phi_b).T
            xi_base[3:, 3:] = right_jacobian_so3(phi_b)
            if len(self._base_idx) == 1:
                xi[:, :, idx] = Ad_bt @ xi_base
            else:
                rows = np.flatnonzero(self.session_index == s)
                xi[np.ix_(rows, np.arange(6), idx)] = Ad_bt[rows] @ xi_base
        if self.n_markers:
            # marker k at m_k in the tool frame moves by v + w x m_k per tool twist [v; w]
            m = self.marker_xyz(x)
            local = xi[:, None, :3, :] - np.einsum("kij,njp->nkip", skew(m), xi[:, 3:, :])
            local[:, np.arange(self.n_markers)[:, None], np.arange(3)[None, :], self._marker_idx] += 1.0
            J_pos = np.einsum("nij,nkjp->nkip", T[:, :3, :3], local)
            J_pos *= self.marker_seen[:, :, None, None]
            J_pos = J_pos.reshape(N, 3 * self.n_markers, n) / self.noise.sigma_position_m
        else:
            J_pos = T[:, :3, :3] @ xi[:, :3, :] / self.noise.sigma_position_m
        if not self.use_orientation:
            return J_pos
        T_meas = self._measured(T)
        e_ori = log_so3(np.swapaxes(T_meas[:, :3, :3], 1, 2) @ T[:, :3, :3])
        J_ori = right_jacobian_inv_so3(e_ori) @ xi[:, 3:, :] / self.noise.sigma_orientation_rad
        return np.concatenate([J_pos, J_ori], axis=1)

    def data_jacobian(self, x) -> np.ndarray:
        """Weighted data Jacobian (N * rows_per_pose, n), rows as :meth:`data_residual`."""
        return self.pose_jacobians(x).reshape(self.n_data_rows, self.n_parameters)

    # ---------------------------------------------------------------- priors
    def prior_residual(self, x) -> np.ndarray:
        """Prior pseudo-observations ``x_k / prior_std_k`` (n_priors,)."""
        return np.asarray(x, dtype=float)[self.prior_index] / self.prior_std

    def prior_jacobian(self) -> np.ndarray:
        """Jacobian of :meth:`prior_residual` (n_priors, n)."""
        P = np.zeros((len(self.prior_index), self.n_parameters))
        P[np.arange(len(self.prior_index)), self.prior_index] = 1.0 / self.prior_std
        return P

    def residual(self, x) -> np.ndarray:
        """Data residuals followed by prior rows."""
        return np.concatenate([self.data_residual(x), self.prior_residual(x)])

    def jacobian(self, x) -> np.ndarray:
        """Jacobian of :meth:`residual` (n_data_rows + n_priors, n)."""
        return np.vstack([self.data_jacobian(x), self.prior_jacobian()])

    def information(self, x=None, include_priors: bool = True) -> np.ndarray:
        """Fisher information ``J^T J`` (n, n) [1/SI^2] at ``x`` (default nominal)."""
        x = self.zero() if x is None else x
        J = self.data_jacobian(x)
        F = J.T @ J
        if include_priors:
            F[self.prior_index, self.prior_index] += 1.0 / self.prior_std**2
        return F

    def replace(self, **changes) -> IdentificationProblem:
        """A copy with some constructor arguments changed (e.g. ``T_world_tool_measured=None``)."""
        kw = {
            "chain": self.chain,
            "parameters": self.parameters,
            "q_rad": self.q_rad,
            "T_world_base0": self.T_world_base0,
            "T_foot_tool0": self.T_foot_tool0,
            "noise": self.noise,
            "T_world_tool_measured": self.T_world_tool_measured,
            "use_orientation": self.use_orientation,
            "backend": self.backend,
            "pose_labels": self.pose_labels,
            "marker_labels": self.marker_labels,
            "marker_xyz0": self.marker_xyz0,
            "p_markers_measured": self.p_markers_measured,
            "session_names": self.session_names,
            "session_index": self.session_index if self.session_names else None,
            "wrench": self.wrench,
            "wrench_frame": self.wrench_frame,
            "torque_point": self.torque_point,
            "link_masses": self.link_masses,
        }
        kw.update(changes)
        if "q_rad" in changes and "wrench" not in changes and self.wrench is not None:
            if np.shape(changes["q_rad"])[0] != self.n_poses:  # other poses: the loads were this set's
                kw["wrench"] = None
        new = kw["parameters"]
        if kw["torque_point"] is not None and new is not self.parameters and "torque_point" not in changes:
            # another registry: carry the torque point over by name (new parameters at nominal)
            old = dict(zip(self.parameters.names, kw["torque_point"], strict=True))
            kw["torque_point"] = np.array([old.get(name, 0.0) for name in new.names])
        return IdentificationProblem(**kw)

    def subset(self, pose_index) -> IdentificationProblem:
        """The same problem restricted to some poses (planner, leverage); ``pose_index``
        indices, a boolean mask or a slice (then the arrays are views)."""
        idx = pose_index if isinstance(pose_index, slice) else np.asarray(pose_index)
        meas = None if self.T_world_tool_measured is None else self.T_world_tool_measured[idx]
        markers = None if self.p_markers_measured is None else self.p_markers_measured[idx]
        if isinstance(idx, slice):
            labels = self.pose_labels[idx]
        else:
            labels = tuple(np.asarray(self.pose_labels, dtype=object)[idx])
        return self.replace(
            q_rad=self.q_rad[idx],
            T_world_tool_measured=meas,
            pose_labels=labels,
            p_markers_measured=markers,
            session_index=self.session_index[idx],
            wrench=None if self.wrench is None else self.wrench[idx],
        )

    def pose_block(self, start: int, stop: int) -> IdentificationProblem:
        """The same problem on the consecutive poses ``start:stop`` (views of the arrays, no copies)."""
        return self.subset(slice(start, stop))

    def with_frames(self, T_world_base0, T_foot_tool0) -> IdentificationProblem:
        """The same problem re-anchored on other nominal frames."""
        return self.replace(T_world_base0=T_world_base0, T_foot_tool0=T_foot_tool0)

    def with_parameters(self, parameters: ParameterRegistry) -> IdentificationProblem:
        """The same poses with another parameter registry (other priors or geometry)."""
        return self.replace(parameters=parameters)


def build_problem(setup, poses, backend: str = "numpy") -> IdentificationProblem:
    """Build the identification problem of a :class:`~optcal.files.setup_file.Setup` and a pose set.

    ``poses`` is a :class:`~optcal.files.measurement_file.PoseSet` (with or without
    measurements). Orientation rows are used when the poses carry measured
    orientations, or for a plan when the setup's noise model has them.
    """
    from optcal.errors import SetupError

    if setup.base.T_nominal is None or setup.tool.T_nominal is None:
        missing = "[base]" if setup.base.T_nominal is None else "[tool]"
        raise SetupError(f"{setup.path}: {missing} nominal frame is required (xyz_m, rpy_rad)")
    use_orientation = poses.has_orientation if poses.T_world_tool is not None else True
    registry = setup.parameters
    markers = tuple(getattr(poses, "marker_labels", ()) or ())
    given = getattr(setup, "marker_xyz_m", {}) or {}
    marker_xyz0 = np.array([given.get(k, np.zeros(3)) for k in markers]).reshape(len(markers), 3)
    if markers and not registry.group_indices("marker").size:
        registry = with_markers(registry, markers)
        std = getattr(setup, "marker_prior_std_m", None)
        if std is not None:
            registry = registry.with_priors(
                {f"marker.{k}.{c}": std for k in markers if k in given for c in "xyz"}
            )
    from optcal.identification.sessions import pose_sessions, session_registry

    names, index = pose_sessions(poses)
    if names:
        registry = session_registry(registry, names, getattr(setup, "tool_per_session", False))
    return IdentificationProblem(
        setup.chain,
        registry,
        poses.q_rad,
        setup.base.T_nominal,
        setup.tool.T_nominal,
        setup.noise,
        poses.T_world_tool,
        use_orientation=use_orientation,
        backend=backend,
        pose_labels=poses.labels,
        marker_labels=markers,
        marker_xyz0=marker_xyz0,
        p_markers_measured=getattr(poses, "p_markers_m", None),
        session_names=names,
        session_index=index,
        wrench=getattr(poses, "wrench", None),
        wrench_frame=setup.measurements.wrench_frame,
        link_masses=link_masses(setup.chain) if getattr(setup, "gravity", False) else None,
    )


def with_markers(parameters: ParameterRegistry, marker_labels) -> ParameterRegistry:
    """The registry plus ``marker.<k>.x/y/z`` (free) for each marker label."""
    from optcal.identification.parameters import Parameter

    extra = [
        Parameter(f"marker.{k}.{c}", "marker", "length", component=c) for k in marker_labels for c in "xyz"
    ]
    return ParameterRegistry([*parameters, *extra])
