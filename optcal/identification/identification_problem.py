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

Built once by :func:`~optcal.identification.problem_from_setup.build_problem`; the calibration solvers, the planner and
the scorer all use the same object. Without measurements (a pose list being
planned) the residuals are zero and only the Jacobian is meaningful.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.identification.identification_jacobian import pose_jacobians, pose_jacobians_and_model
from optcal.identification.noise_model import NoiseModel
from optcal.identification.parameter_columns import parameter_columns
from optcal.identification.parameters import ParameterRegistry
from optcal.identification.pose_errors import model_errors, weighted_rows
from optcal.identification.problem_copies import pose_subset, replaced
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import frame_error
from optcal.statics.gravity_torque import LinkMasses, gravity_torques
from optcal.statics.joint_torque import joint_torques

__all__ = ["POSE_BLOCK", "IdentificationProblem", "NoiseModel"]

POSE_BLOCK = 20_000  # poses per block of the residual evaluation (bounded temporaries)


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
        q_rad: npt.ArrayLike,
        T_world_base0: npt.ArrayLike,
        T_foot_tool0: npt.ArrayLike,
        noise: NoiseModel,
        T_world_tool_measured: npt.ArrayLike | None = None,
        use_orientation: bool = True,
        backend: str = "numpy",
        pose_labels: Sequence[str] | None = None,
        marker_labels: Sequence[str] = (),
        marker_xyz0: npt.ArrayLike | None = None,
        p_markers_measured: npt.ArrayLike | None = None,
        session_names: Sequence[str] = (),
        session_index: npt.ArrayLike | None = None,
        wrench: npt.ArrayLike | None = None,
        wrench_frame: str = "world",
        torque_point: npt.ArrayLike | None = None,
        link_masses: LinkMasses | None = None,
    ) -> None:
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
            raise ArgumentError("pose_labels", "must have one label per pose")
        self.marker_labels = tuple(str(k) for k in marker_labels)
        K = len(self.marker_labels)
        self.marker_xyz0 = np.zeros((K, 3)) if marker_xyz0 is None else np.asarray(marker_xyz0, float)
        self.p_markers_measured = (
            None if p_markers_measured is None else np.asarray(p_markers_measured, float)
        )
        if K and self.p_markers_measured is not None and self.p_markers_measured.shape != (n, K, 3):
            raise ArgumentError("p_markers_measured", f"must have shape ({n}, {K}, 3)")
        self.wrench = None if wrench is None else np.asarray(wrench, dtype=float)
        if self.wrench is not None and self.wrench.shape != (n, 6):
            raise ArgumentError("wrench", f"must have shape ({n}, 6), got {self.wrench.shape}")
        self.wrench_frame = wrench_frame
        self.torque_point = None if torque_point is None else np.asarray(torque_point, dtype=float)
        self.link_masses = link_masses
        self.session_names = tuple(str(v) for v in session_names)
        self.session_index = (
            np.zeros(n, dtype=int) if session_index is None else np.asarray(session_index, dtype=int)
        )
        S = self.n_sessions
        if self.session_index.shape != (n,) or (n and not 0 <= self.session_index.min() <= self.session_index.max() < S):
            raise ArgumentError("session_index", f"must hold one session index in [0, {S}) per pose")
        self.columns = parameter_columns(chain, parameters, self.marker_labels, self.session_names)
        """Where each parameter acts (:class:`~optcal.identification.parameter_columns.ParameterColumns`)."""
        self.tool_session_index = self.session_index if self.tool_per_session else np.zeros(n, dtype=int)
        """(N,) each pose's row of :attr:`columns` ``.tool`` (all 0 with one tool shared)."""
        self.tau_Nm = np.zeros((n, chain.n_joints))
        if (self.wrench is not None and np.any(self.wrench)) or link_masses is not None:
            self.tau_Nm = self.applied_torques(
                self.zero() if self.torque_point is None else self.torque_point
            )
        ps = parameters.prior_std()
        self.prior_index = np.flatnonzero(np.isfinite(ps) & (np.nan_to_num(ps) > 0))
        self.prior_std = ps[self.prior_index]

    @property
    def measured_tool_poses(self) -> np.ndarray:
        """:attr:`T_world_tool_measured` (N, 4, 4); :class:`~optcal.errors.ArgumentError` for a plan."""
        if self.T_world_tool_measured is None:
            raise ArgumentError("problem", "has no measured tool poses (a plan): give T_world_tool_measured")
        return self.T_world_tool_measured

    @property
    def measured_markers(self) -> np.ndarray:
        """:attr:`p_markers_measured` (N, K, 3); :class:`~optcal.errors.ArgumentError` without them."""
        if self.p_markers_measured is None:
            raise ArgumentError("problem", "has no measured marker positions: give p_markers_measured")
        return self.p_markers_measured

    @property
    def n_sessions(self) -> int:
        """Measuring sessions (1 without a session column)."""
        return max(len(self.session_names), 1)

    @property
    def tool_per_session(self) -> bool:
        """Whether each session has its own tool frame (``tool.<session>.*``)."""
        return len(self.columns.tool) > 1

    def session_nominal(self, group: str) -> np.ndarray:
        """Nominal frames (S or 1, 4, 4) of ``"base"`` or ``"tool"``, one per row of its parameters."""
        T0 = self.T_world_base0 if group == "base" else self.T_foot_tool0
        rows = len(self.columns.base if group == "base" else self.columns.tool)
        return np.broadcast_to(T0, (rows, 4, 4)) if T0.ndim == 2 else T0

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

    def marker_xyz(self, x: npt.ArrayLike) -> np.ndarray:
        """Marker positions in the tool frame (K, 3) [m] at parameters ``x``."""
        return self.marker_xyz0 + np.asarray(x, dtype=float)[self.columns.markers]

    def predict_markers(self, x: np.ndarray) -> np.ndarray:
        """Model marker positions in the world frame (N, K, 3) [m] at parameters ``x``."""
        T = self.predict(x)
        return T[:, None, :3, 3] + np.einsum("nij,kj->nki", T[:, :3, :3], self.marker_xyz(x))

    def zero(self) -> np.ndarray:
        """The nominal parameter vector (all errors and offsets zero)."""
        return np.zeros(self.n_parameters)

    def joint_angles(self, x: npt.ArrayLike, deflected: bool = True) -> np.ndarray:
        """Model joint angles ``t = q + dq + C·tau`` (N, n_joints) [rad] (``deflected=False``:
        ``q + dq``, the configuration the torques are evaluated at)."""
        x = np.asarray(x, dtype=float)
        t = self.q_rad.copy()
        cols = self.columns
        t[:, cols.offset_joints] += x[cols.offset]
        if deflected and cols.compliance.size:
            t[:, cols.compliance_joints] += self.tau_Nm[:, cols.compliance_joints] * x[cols.compliance]
        return t

    @property
    def n_loaded(self) -> int:
        """Poses with a non-zero applied wrench."""
        return 0 if self.wrench is None else int(np.count_nonzero(np.any(self.wrench != 0, axis=1)))

    def applied_torques(self, x: np.ndarray) -> np.ndarray:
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

    def with_torques_at(self, x: npt.ArrayLike) -> IdentificationProblem:
        """The same problem with ``tau`` evaluated at parameters ``x`` (see the module docstring)."""
        return self.replace(torque_point=np.asarray(x, dtype=float).copy())

    def deflection_rad(self, x: np.ndarray) -> np.ndarray:
        """Joint deflections ``C·tau`` (N, n_joints) [rad; m for a prismatic joint] at ``x``."""
        return self.joint_angles(x) - self.joint_angles(x, deflected=False)

    def chain_at(self, x: np.ndarray) -> Chain:
        """The chain with the geometry errors of ``x`` folded into its joint placements."""
        return self.columns.chain_at(self.chain, x)

    def session_frames(self, x: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(T_world_base (S, 4, 4), T_foot_tool (S or 1, 4, 4))`` at parameters ``x``, per session."""
        x = np.asarray(x, dtype=float)
        out = []
        for group, idx in (("base", self.columns.base), ("tool", self.columns.tool)):
            T0 = self.session_nominal(group)
            out.append(np.stack([T0[s] @ frame_error(x[row[:3]], x[row[3:]]) for s, row in enumerate(idx)]))
        return out[0], out[1]

    def frames(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(T_world_base, T_foot_tool)`` (4, 4) at parameters ``x`` (one session; else
        :meth:`session_frames`)."""
        if self.n_sessions > 1:
            raise ArgumentError(
                "problem",
                f"has {self.n_sessions} sessions ({', '.join(self.session_names)}), one base frame each: "
                "use session_frames(x)",
            )
        T_wb, T_ft = self.session_frames(x)
        return T_wb[0], T_ft[0]

    def pose_frames(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each pose's ``(T_world_base, T_foot_tool)``: (N, 4, 4), or (4, 4) shared by every pose."""
        T_wb, T_ft = self.session_frames(x)
        return (
            T_wb[0] if len(T_wb) == 1 else T_wb[self.session_index],
            T_ft[0] if len(T_ft) == 1 else T_ft[self.tool_session_index],
        )

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Model tool poses ``T_world_tool`` (N, 4, 4) at parameters ``x``."""
        T_wb, T_ft = self.pose_frames(x)
        return T_wb @ fk(self.chain_at(x), self.joint_angles(x), self.backend) @ T_ft

    def measured_poses(self, T_model: np.ndarray) -> np.ndarray:
        """The measured tool poses (N, 4, 4); for a plan (none measured) ``T_model`` itself."""
        return T_model if self.T_world_tool_measured is None else self.T_world_tool_measured

    def pose_errors(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unweighted errors: position (N, 3) [m] (with K markers (N, 3K), zero where a
        marker is missing: see :attr:`marker_seen`) and orientation (N, 3) [rad]
        (:mod:`optcal.identification.pose_errors`).

        Computed in blocks of :data:`POSE_BLOCK` poses (each pose's errors are its own),
        so a large data set's temporaries stay small."""
        if self.n_poses > POSE_BLOCK:
            blocks = range(0, self.n_poses, POSE_BLOCK)
            parts = [self.pose_block(a, a + POSE_BLOCK).pose_errors(x) for a in blocks]
            return np.concatenate([p for p, _ in parts]), np.concatenate([o for _, o in parts])
        return model_errors(self, self.predict(x), x)

    def weighted_errors(self, errors: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """The weighted data residuals (N * rows_per_pose,) of :meth:`pose_errors`' ``errors``."""
        return weighted_rows(self, *errors)

    def data_residual(self, x: np.ndarray) -> np.ndarray:
        """Weighted data residuals (N * rows_per_pose,) [1]."""
        return weighted_rows(self, *self.pose_errors(x))

    def errors_and_jacobians(self, x: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
        """``(pose_errors(x), pose_jacobians(x))``, the same numbers, the kinematics evaluated once
        (:func:`~optcal.identification.identification_jacobian.pose_jacobians_and_model`); all poses
        at once, so for a block of them (:meth:`pose_block`, as the stacked R factor takes them)."""
        J, T = pose_jacobians_and_model(self, x)
        return model_errors(self, T, x), J

    def pose_jacobians(self, x: np.ndarray) -> np.ndarray:
        """Per-pose blocks of the weighted data Jacobian (N, rows_per_pose, n) [1/SI]
        (:mod:`optcal.identification.identification_jacobian`)."""
        return pose_jacobians(self, x)

    def data_jacobian(self, x: np.ndarray) -> np.ndarray:
        """Weighted data Jacobian (N * rows_per_pose, n), rows as :meth:`data_residual`."""
        return self.pose_jacobians(x).reshape(self.n_data_rows, self.n_parameters)

    def prior_residual(self, x: npt.ArrayLike) -> np.ndarray:
        """Prior pseudo-observations ``x_k / prior_std_k`` (n_priors,)."""
        return np.asarray(x, dtype=float)[self.prior_index] / self.prior_std

    def prior_jacobian(self) -> np.ndarray:
        """Jacobian of :meth:`prior_residual` (n_priors, n)."""
        P = np.zeros((len(self.prior_index), self.n_parameters))
        P[np.arange(len(self.prior_index)), self.prior_index] = 1.0 / self.prior_std
        return P

    def residual(self, x: np.ndarray) -> np.ndarray:
        """Data residuals followed by prior rows."""
        return np.concatenate([self.data_residual(x), self.prior_residual(x)])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Jacobian of :meth:`residual` (n_data_rows + n_priors, n)."""
        return np.vstack([self.data_jacobian(x), self.prior_jacobian()])

    def replace(self, **changes: Any) -> IdentificationProblem:
        """A copy with some constructor arguments changed (e.g. ``T_world_tool_measured=None``;
        :func:`~optcal.identification.problem_copies.replaced`)."""
        return replaced(self, **changes)

    def subset(self, pose_index: npt.ArrayLike | slice) -> IdentificationProblem:
        """The same problem restricted to some poses (planner, leverage); ``pose_index``
        indices, a boolean mask or a slice (then the arrays are views)."""
        return pose_subset(self, pose_index)

    def pose_block(self, start: int, stop: int) -> IdentificationProblem:
        """The same problem on the consecutive poses ``start:stop`` (views of the arrays, no copies)."""
        return self.subset(slice(start, stop))

