"""Stick figures of a serial robot for the 3-D views: base, joint origins, tip, as polylines [mm].

A stick figure is drawn with lines only (no meshes): from the robot's base through
the origin of every joint frame (:func:`optcal.kinematics.forward_kinematics.joint_frames`) to
its tip (:func:`optcal.kinematics.forward_kinematics.fk`), optionally on to a tool frame
fixed on the tip. :func:`optcal.reports.positions_figure.positions_3d` draws them (``sticks``).
"""

from __future__ import annotations

import numpy as np

from optcal.errors import ArgumentError
from optcal.files.units import m_to_mm
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk, joint_frames

__all__ = ["chain_sticks_mm", "session_sticks_mm"]


def chain_sticks_mm(chain: Chain, t_rad, T_world_base=None, T_tip_end=None) -> list[np.ndarray]:
    """One (n_joints + 2, 3) polyline [mm] per configuration, in the world frame.

    Args:
        chain: the robot.
        t_rad: (k, n_joints) joint angles of the model [rad] (a (n_joints,) row for one).
        T_world_base: (4, 4) the robot's base in the world, or None (the base is the world).
        T_tip_end: (4, 4) the end point's frame on the tip (a tool, a measuring TCP), or None.
    Rows: the base's origin, each joint frame's origin, the end point.
    """
    t = np.atleast_2d(np.asarray(t_rad, dtype=float))
    if t.ndim != 2 or t.shape[1] != chain.n_joints:
        raise ArgumentError("t_rad", f"must have shape (k, {chain.n_joints}), got {np.shape(t_rad)}")
    T0 = np.eye(4) if T_world_base is None else np.asarray(T_world_base, dtype=float)
    T_end = np.eye(4) if T_tip_end is None else np.asarray(T_tip_end, dtype=float)
    origins = (T0 @ joint_frames(chain, t))[:, :, :3, 3]
    ends = (T0 @ fk(chain, t) @ T_end)[:, :3, 3]
    return [m_to_mm(np.vstack([T0[:3, 3], o, e])) for o, e in zip(origins, ends, strict=True)]


def session_sticks_mm(setup, q_rad, q_measurer_rad, poses) -> dict[str, list[np.ndarray]]:
    """Both robots at ``poses`` (indices) of a session, for :func:`optcal.reports.positions_figure.positions_3d`'s ``sticks``.

    Args:
        setup: the setup (:class:`optcal.files.setup_file.Setup`): the limb at its nominal base and
            tool, the measurer (when it names one) from the world's origin to its TCP
            (the setup's ``[measurer_tcp]``).
        q_rad: (k, n_joints) the limb's joint angles [rad]; q_measurer_rad: (k, n_measurer)
            the measurer's, or None.
    Returns legend label -> polylines [mm]: the measurer's TCP meets the limb's tool
    point at each planned pose.
    """
    from optcal.planners.plan.plan_settings import plan_settings  # the [measurer_tcp] table is the planner's

    idx = np.asarray(list(poses), dtype=int)
    if idx.size == 0:
        return {}
    words = ", ".join(str(i + 1) for i in idx)
    out = {
        f"limb at pose {words}": chain_sticks_mm(
            setup.chain, np.asarray(q_rad)[idx], setup.base.T_nominal, setup.tool.T_nominal
        )
    }
    if setup.measurer is not None and q_measurer_rad is not None:
        out[f"measurer at pose {words}"] = chain_sticks_mm(
            setup.measurer, np.asarray(q_measurer_rad)[idx], None, plan_settings(setup).T_flange_tcp
        )
    return out
