"""The drive: the limb servoed along its trajectory, the measurer following in zero-impedance mode, step by step.

1. **Bolt-up.** The limb starts at the trajectory's first point (its true joint
   angles are the encoder readings plus the true offsets); the measurer starts at
   the plan's start configuration moved onto the limb's tool frame by a few
   damped least-squares steps (the operator guides the flange to the foot and
   bolts it: with a true limb off its nominal model the foot is not quite where
   the plan expected it).
2. **Steps.** MuJoCo integrates the welded pair, one ``mj_step`` at a time. The limb's servo references are the controller's samples
   of ``leg_trajectory.yaml`` at every step (plus the true offsets: the servo
   closes its loop on the encoders). The measurer's torque motors carry, held
   over each control period, the elbow's null-space torque
   ``k N (a_plan - a)`` (``N = I - J⁺J`` of its tool-frame Jacobian ``J``;
   only with an elbow stiffness) and, during a loaded dwell, the torques
   ``J^T w`` with which it applies the planned wrench ``w`` to the foot.
3. **Blocks.** The steps come out in blocks of about a second
   (:class:`DriveBlock`), so whatever consumes them (the metrics, the
   recording) holds a second at a time, whatever the session's length.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import SetupError, SolverError
from optcal.files.units import m_to_mm, quaternion_to_matrix, rad_to_deg
from optcal.option_words import option
from optcal.planners.rehearsal.physics_model import MjData, MjModel, PhysicsModel
from optcal.planners.rehearsal.planned_session import PlannedSession, Segment
from optcal.planners.rehearsal.rehearsal_settings import RehearsalSettings
from optcal.planners.session.controller_interpolation import sample_trajectory

__all__ = ["DriveBlock", "bolt_up", "drive_session"]

_BLOCK_S = 1.0  # steps handed out per block [s of session]
_BOLT_TOL = 1e-10  # [m] and [rad]: the bolt-up's tool frames coincide to this
_BOLT_STEPS = 60


@dataclass(frozen=True)
class DriveBlock:
    """B consecutive engine steps, each row the state after its step (SI units).

    Attributes:
        t_s: (B,) time from the session's start [s].
        q_limb_rad, qd_limb_rad_s: (B, n) the limb's true joint angles and speeds (encoder
            readings = angle minus the true offset).
        q_limb_ref_rad: (B, n) the servo's references at those times (encoder readings).
        q_measurer_rad, qd_measurer_rad_s: (B, m) the measurer's joints.
        tau_limb_Nm, tau_measurer_Nm: (B, n), (B, m) each joint's drive torque [N·m].
        distance_m: (B, P) surface distance of each checked pair of bodies [m]
            (:attr:`PhysicsModel.distance_pairs`; capped at the settings' cutoff).
        limb_tool_m, measurer_tool_m: (B, 3) the two tool frames' origins in the world [m].
        limb_tool_R, measurer_tool_R: (B, 3, 3) their rotations.
        wrench: (B, 6) the wrench the measurer applies to the tool [N, N·m] (zero: unloaded),
            in the plan's wrench frame.
    """

    t_s: np.ndarray
    q_limb_rad: np.ndarray
    qd_limb_rad_s: np.ndarray
    q_limb_ref_rad: np.ndarray
    q_measurer_rad: np.ndarray
    qd_measurer_rad_s: np.ndarray
    tau_limb_Nm: np.ndarray
    tau_measurer_Nm: np.ndarray
    distance_m: np.ndarray
    limb_tool_m: np.ndarray
    measurer_tool_m: np.ndarray
    limb_tool_R: np.ndarray
    measurer_tool_R: np.ndarray
    wrench: np.ndarray


def _tool_jacobian(pm: PhysicsModel, data: MjData) -> np.ndarray:
    """(6, m) Jacobian of the measurer's tool frame (linear; angular, world axes) over its joints."""
    import mujoco

    jacp, jacr = np.zeros((3, pm.model.nv)), np.zeros((3, pm.model.nv))
    mujoco.mj_jacSite(pm.model, data, jacp, jacr, pm.measurer_tool_site)
    return np.vstack([jacp, jacr])[:, pm.measurer_qpos]


def _site_pose_error(model: MjModel, data: MjData, a: str, b: str) -> np.ndarray:
    """(6,) position [m] and rotation-vector [rad] error taking site ``b`` onto site ``a``, world axes."""
    from optcal.kinematics.rigid_motion import log_so3

    ia, ib = model.site(a).id, model.site(b).id
    Ra, Rb = data.site_xmat[ia].reshape(3, 3), data.site_xmat[ib].reshape(3, 3)
    return np.concatenate([data.site_xpos[ia] - data.site_xpos[ib], Rb @ log_so3(Rb.T @ Ra)])


def bolt_up(pm: PhysicsModel, q_limb_rad: np.ndarray, q_measurer_rad: np.ndarray) -> MjData:
    """A ``mujoco.MjData`` with the limb at ``q_limb_rad`` (n,) and the measurer moved from
    ``q_measurer_rad`` (m,) until its tool frame is the limb's; SetupError when it cannot reach it."""
    import mujoco

    model = pm.model
    data = mujoco.MjData(model)
    data.qpos[pm.limb_qpos] = q_limb_rad
    data.qpos[pm.measurer_qpos] = q_measurer_rad
    for _ in range(_BOLT_STEPS):
        mujoco.mj_kinematics(model, data)
        err = _site_pose_error(model, data, "limb/tool", "measurer/tool")
        if np.max(np.abs(err)) < _BOLT_TOL:
            break
        mujoco.mj_comPos(model, data)
        J = _tool_jacobian(pm, data)
        data.qpos[pm.measurer_qpos] += J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(6), err)
    else:
        raise SetupError(
            f"the measurer cannot be bolted to the foot at the session's start: its tool frame stays "
            f"{m_to_mm(np.linalg.norm(err[:3])):.1f} mm and {rad_to_deg(np.linalg.norm(err[3:])):.2f} deg away "
            "(the start configuration is far from the foot, or the foot out of reach)"
        )
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    return data


def _segment_torque(
    pm: PhysicsModel,
    data: MjData,
    session: PlannedSession,
    seg: Segment | None,
    settings: RehearsalSettings,
    a_plan: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The measurer's motor torques (m,) over the next control period in segment ``seg`` (or None), and the
    applied wrench (6,)."""
    tau = np.zeros(pm.measurer_qpos.size)
    wrench = np.zeros(6)
    loaded = seg is not None and seg.wrench is not None
    seg_wrench = None if seg is None else seg.wrench
    if not (loaded or settings.elbow_held):
        return tau, wrench
    J = _tool_jacobian(pm, data)
    if settings.elbow_held and a_plan is not None:  # a_plan: the planned measurer, given when held
        error = a_plan - data.qpos[pm.measurer_qpos]
        # the part of the error that moves no tool frame: (I - J^T (J J^T)^-1 J) error
        # (least squares: at a singular configuration J J^T has no inverse, the projection still holds)
        tau += settings.elbow_stiffness_Nm_rad * (error - J.T @ np.linalg.lstsq(J @ J.T, J @ error, rcond=None)[0])
    if seg_wrench is not None:  # loaded
        wrench = np.asarray(seg_wrench, dtype=float)
        w = wrench
        if session.wrench_frame == "tool":
            R = data.site_xmat[pm.measurer_tool_site].reshape(3, 3)
            w = np.concatenate([R @ wrench[:3], R @ wrench[3:]])
        tau += J.T @ w
    return tau, wrench


def drive_session(
    pm: PhysicsModel,
    session: PlannedSession,
    settings: RehearsalSettings,
    offsets_rad: npt.ArrayLike | None = None,
) -> Iterator[DriveBlock]:
    """Drive the session (module docstring); yields :class:`DriveBlock` in time order.

    ``offsets_rad`` (n,): the limb's true joint offsets (t = q + dq), zero by default. A simulation that
    goes unstable (MuJoCo's bad-state warnings: it would reset and go on) is a :class:`SolverError`.
    """
    import mujoco

    quiet = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)  # counted in data.warning, said once by the error
    try:
        yield from _drive(pm, session, settings, offsets_rad)
    finally:
        mujoco.set_mju_user_warning(quiet)


_UNSTABLE = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL")


def _unstable(data: MjData, t_s: float, settings: RehearsalSettings) -> SolverError | None:
    import mujoco

    bad = [w[7:].lower() for w in _UNSTABLE if data.warning[int(getattr(mujoco.mjtWarning, w))].number > 0]
    if not np.all(np.isfinite(data.qpos)) or not np.all(np.isfinite(data.qvel)):
        bad.append("a state not finite")
    if not bad:
        return None
    return SolverError(
        f"the rehearsal's simulation went unstable by t = {t_s:.3f} s (MuJoCo: {', '.join(bad)}): "
        f"a stiffness too high for the engine's {settings.timestep_s:g} s step and {settings.control_period_s:g} s "
        f"control period (elbow {settings.elbow_stiffness_Nm_rad:g} N·m/rad); lower {option('elbow_stiffness_Nm_rad')}"
    )


def _drive(
    pm: PhysicsModel, session: PlannedSession, settings: RehearsalSettings, offsets_rad: npt.ArrayLike | None
) -> Iterator[DriveBlock]:
    import mujoco

    model, traj = pm.model, session.trajectory
    dq = np.zeros(traj.positions.shape[1]) if offsets_rad is None else np.asarray(offsets_rad, float)
    dt = settings.timestep_s
    data = bolt_up(pm, traj.positions[0] + dq, session.q_measurer_rad[0])
    n_steps = int(np.ceil(session.duration_s / dt - 1e-9))
    period = settings.steps_per("control_period_s")
    block = max(period, period * round(_BLOCK_S / (period * dt)))
    sens, act = pm.sensors, pm.actuators
    torque = act["measurer_torque"]
    starts = np.array([s.start_s for s in session.segments])
    ends = np.array([s.end_s for s in session.segments])
    for b0 in range(0, n_steps, block):
        b1 = min(n_steps, b0 + block)
        t_start = np.arange(b0, b1) * dt  # the time at each step's start: its reference
        q_ref, qd_ref, _ = sample_trajectory(traj, np.arange(b0, b1 + 1) * dt)  # and one step on, at its end
        a_plan = session.planned_measurer_rad(t_start[::period]) if settings.elbow_held else None
        k = np.searchsorted(starts, t_start[::period], side="right") - 1  # the segment of each period
        within = (k >= 0) & (t_start[::period] < ends[np.maximum(k, 0)])
        ctrl = np.zeros((b1 - b0, model.nu))
        ctrl[:, act["limb_position"]] = q_ref[:-1] + dq
        ctrl[:, act["limb_velocity"]] = qd_ref[:-1]
        qpos, qvel = np.empty((b1 - b0, model.nq)), np.empty((b1 - b0, model.nv))
        sensordata = np.empty((b1 - b0, model.nsensordata))
        wrench = np.zeros((b1 - b0, 6))
        for i in range(b1 - b0):
            if i % period == 0:  # the measurer's controller: its torques for the next period
                failed = _unstable(data, (b0 + i) * dt, settings)
                if failed is not None:
                    raise failed
                j = i // period
                seg = session.segments[k[j]] if within[j] else None
                tau, w = _segment_torque(pm, data, session, seg, settings, None if a_plan is None else a_plan[j])
                ctrl[i : i + period, torque] = tau
                wrench[i : i + period] = w
            data.ctrl[:] = ctrl[i]
            mujoco.mj_step(model, data)
            qpos[i], qvel[i], sensordata[i] = data.qpos, data.qvel, data.sensordata
        t_end = (np.arange(b0, b1) + 1) * dt
        failed = _unstable(data, float(t_end[-1]), settings)
        if failed is not None:
            raise failed
        yield DriveBlock(
            t_s=t_end,
            q_limb_rad=qpos[:, pm.limb_qpos],
            qd_limb_rad_s=qvel[:, pm.limb_qpos],
            q_limb_ref_rad=q_ref[1:],
            q_measurer_rad=qpos[:, pm.measurer_qpos],
            qd_measurer_rad_s=qvel[:, pm.measurer_qpos],
            tau_limb_Nm=sensordata[:, sens["limb_torque"]],
            tau_measurer_Nm=sensordata[:, sens["measurer_torque"]],
            distance_m=sensordata[:, sens["distance"]],
            limb_tool_m=sensordata[:, sens["limb_tool_pos"]],
            measurer_tool_m=sensordata[:, sens["measurer_tool_pos"]],
            limb_tool_R=quaternion_to_matrix(sensordata[:, sens["limb_tool_quat"]]),
            measurer_tool_R=quaternion_to_matrix(sensordata[:, sens["measurer_tool_quat"]]),
            wrench=wrench,
        )
