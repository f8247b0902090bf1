"""A session the lab can run: the poses in order, every move checked, the robots' paths timed.

:class:`RunnableSession` is what :mod:`.session_chaining` builds and
:mod:`.session_export` writes: the measurer's branch and start configuration
(set before the flange is bolted to the foot), the foot pose to bolt at, the
continuous measurer configuration at every pose and waypoint, each move's
time (the time law of :mod:`.time_law`), least clearance and least measurer
margin (over the elbow band), the elbow's room at every pose, the loaded
measurements, and what the chaining cost in D-efficiency.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from optcal.errors import OptcalError
from optcal.files.units import m_to_mm, matrix_to_kuka_abc_deg, rad_to_deg

if TYPE_CHECKING:
    from optcal.planners.session.branch_margin import BranchMargin
    from optcal.planners.session.timed_move import SessionMotion

__all__ = ["ELBOW_ASSUMPTION", "RunnableSession", "SessionError"]

ELBOW_ASSUMPTION = (
    "free: the iiwa in zero-impedance (gravity compensation, no Cartesian or null-space stiffness), nothing "
    "commands its elbow; every move holds with the elbow anywhere within the elbow band of the planned angle; "
    "at each pose compare a1..a7 with session.csv and guide the elbow back by hand if it strayed further"
)
"""What the session assumes of the measurer's elbow, and what the operator does (summary, plan.json, docs)."""


class SessionError(OptcalError):
    """The poses cannot be chained into a session the robots can run (the message names the move)."""


@dataclass(frozen=True, eq=False)
class RunnableSession:
    """A checked session (k poses, W waypoints, k + 1 moves from home back to home).

    Attributes:
        limb_joint_names, measurer_joint_names: column names.
        branch: the measurer's IK branch ``4 * elbow + 2 * shoulder + wrist`` (see
            :mod:`optcal.planners.reachability.spherical_arm_ik`), kept for the whole session.
        home_rad: (n,) the limb's start and end configuration [rad].
        measurer_start_rad: (7,) the measurer's configuration at home [rad]: set it before bolting.
        T_world_tool_home: (4, 4) the tool (foot) pose to bolt at, in the measurer's base [m].
        q_rad: (k, n) the limb's poses in measuring order [rad].
        q_measurer_rad: (k, 7) the measurer's continuous configuration at each pose [rad].
        move_from, move_to: (k + 1,) pose ids of each move's ends (0 = home, 1..k the poses).
        move_time_s: (k + 1,) least time of each move under the speed limits [s].
        move_min_clearance_m: (k + 1,) least body clearance along each move [m] (inf: not checked).
        move_min_margin_rad: (k + 1,) least distance of the measurer's joints to its hard limits [rad].
        move_n_via: (k + 1,) via-poses each move passes (no measurement there).
        t_s: (W,) time of each waypoint from the start [s].
        waypoint_q_rad: (W, n) the limb's joints at each waypoint [rad].
        waypoint_q_measurer_rad: (W, 7) the measurer's joints at each waypoint [rad].
        waypoint_measure: (W,) pose id measured at that waypoint, 0 elsewhere.
        dwell_s: standing time per measurement [s]; speed_fraction: share of the speed limits.
        resolution_rad: largest joint step between waypoints [rad].
        waypoint_qd_rad_s, waypoint_qdd_rad_s2: (W, n) the limb's joint velocities and
            accelerations at each waypoint [rad/s, rad/s²] (the time law's; zero at rest).
        waypoint_load: (W,) l >= 1 at the waypoint of the l-th loaded measurement of a pose, else 0.
        move_speed_only_s: (k + 1,) each move's time under the speed limits alone [s] (comparison).
        acceleration_fraction: share of the acceleration limits; elbow_band_rad: the band
            every move is checked over [rad].
        pose_labels: (k,) the poses' labels (plan.csv's ``pose`` column).
        pose_elbow_rad: (k,) the planned elbow angle at each pose [rad] (the closed form's psi).
        pose_elbow_room_rad: (k, 2) how far the elbow may turn below / above it at each pose,
            limits and clearance kept [rad].
        via_q_rad: (V, n) the via-poses the moves pass [rad]; via_after: (V,) the move each
            belongs to (index into the moves); via_q_measurer_rad: (V, 7) the measurer there [rad].
        end_rad: (n,) where the session ends when not at home (a resumed session), else None.
        motion: the session at any instant (:class:`~optcal.planners.session.timed_move.SessionMotion`).
        pose_loads: (k,) loaded measurements at each pose (after its unloaded one).
        dropped: (label, why) of design poses left out to make the session runnable.
        warnings: what the summary states as warnings (a shorter session, a re-bolt).
        notes: what the summary adds (a quicker order of the same poses).
        branch_margin: how far the measurer's branch joints stay from 0 along the session, on the model
            and the prior corners (:class:`~optcal.planners.session.branch_margin.BranchMargin`), or None.
        d_efficiency_selected, d_efficiency_session: D-efficiency of the selected design and of
            the chained one (None when not planned from a pool).
        swaps: (pose id, reason) of the poses the chaining replaced.
        transitions_checked: moves checked while chaining; check_seconds: their wall time.
    """

    limb_joint_names: tuple[str, ...]
    measurer_joint_names: tuple[str, ...]
    branch: int
    home_rad: np.ndarray
    measurer_start_rad: np.ndarray
    T_world_tool_home: np.ndarray
    q_rad: np.ndarray
    q_measurer_rad: np.ndarray
    move_from: np.ndarray
    move_to: np.ndarray
    move_time_s: np.ndarray
    move_min_clearance_m: np.ndarray
    move_min_margin_rad: np.ndarray
    move_n_via: np.ndarray
    t_s: np.ndarray
    waypoint_q_rad: np.ndarray
    waypoint_q_measurer_rad: np.ndarray
    waypoint_measure: np.ndarray
    dwell_s: float
    speed_fraction: float
    resolution_rad: float
    d_efficiency_selected: float | None = None
    d_efficiency_session: float | None = None
    swaps: tuple[tuple[int, str], ...] = ()
    transitions_checked: int = 0
    check_seconds: float = 0.0
    waypoint_qd_rad_s: np.ndarray | None = None
    waypoint_qdd_rad_s2: np.ndarray | None = None
    waypoint_load: np.ndarray | None = None
    move_speed_only_s: np.ndarray | None = None
    acceleration_fraction: float | None = None
    elbow_band_rad: float = 0.0
    pose_labels: tuple[str, ...] = ()
    pose_elbow_rad: np.ndarray | None = None
    pose_elbow_room_rad: np.ndarray | None = None
    via_q_rad: np.ndarray | None = None
    via_after: np.ndarray | None = None
    via_q_measurer_rad: np.ndarray | None = None
    end_rad: np.ndarray | None = None
    motion: SessionMotion | None = None
    pose_loads: np.ndarray | None = None
    dropped: tuple[tuple[str, str], ...] = ()
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    branch_margin: BranchMargin | None = None

    @property
    def n_poses(self) -> int:
        return int(self.q_rad.shape[0])

    @property
    def total_time_s(self) -> float:
        """Moves plus dwell at every measurement (loaded ones included) [s]."""
        return float(self.t_s[-1]) if self.t_s.size else 0.0

    @property
    def n_measurements(self) -> int:
        """Measurements taken: one per pose plus the loaded ones."""
        return self.n_poses + (0 if self.pose_loads is None else int(np.sum(self.pose_loads)))

    def listed_vias(self) -> list[int]:
        """Indices of the via-poses a pose list must carry: those that are not the session's own poses,
        home or end (``plan --check`` passes a list's own poses on the way by itself)."""
        if self.via_q_rad is None or not len(self.via_q_rad):
            return []
        own = np.vstack([self.q_rad, self.home_rad[None], *([] if self.end_rad is None else [self.end_rad[None]])])
        far = np.abs(self.via_q_rad[:, None] - own[None]).max(axis=2).min(axis=1) > 1e-9
        return [int(v) for v in np.flatnonzero(far)]

    @property
    def labels(self) -> tuple[str, ...]:
        """(k,) the poses' labels (``"1"`` … ``"k"`` unless the session was given others)."""
        return self.pose_labels or tuple(str(i + 1) for i in range(self.n_poses))

    @property
    def d_efficiency_cost(self) -> float | None:
        """What chaining cost: selected minus chained D-efficiency (fraction, >= 0 in practice)."""
        if self.d_efficiency_selected is None or self.d_efficiency_session is None:
            return None
        return self.d_efficiency_selected - self.d_efficiency_session

    def to_json(self) -> dict[str, Any]:
        """The ``session`` entry of ``plan.json`` (deg, mm, s)."""
        xyz = m_to_mm(self.T_world_tool_home[:3, 3])
        abc = matrix_to_kuka_abc_deg(self.T_world_tool_home[None, :3, :3])[0]

        def clear(v: float) -> float | None:
            return None if not np.isfinite(v) else float(m_to_mm(v))

        elbow = None
        if self.pose_elbow_rad is not None and self.pose_elbow_room_rad is not None:
            elbow = [
                {"pose": label, "psi_deg": float(rad_to_deg(p)), "room_below_deg": float(rad_to_deg(r[0])),
                 "room_above_deg": float(rad_to_deg(r[1]))}
                for label, p, r in zip(self.labels, self.pose_elbow_rad, self.pose_elbow_room_rad, strict=True)
            ]
        return {
            "total_time_s": self.total_time_s,
            "move_time_s": float(self.move_time_s.sum()),
            "move_time_speed_only_s": None if self.move_speed_only_s is None else float(self.move_speed_only_s.sum()),
            "n_measurements": self.n_measurements,
            "n_loaded_measurements": self.n_measurements - self.n_poses,
            "dwell_s": self.dwell_s,
            "speed_fraction": self.speed_fraction,
            "acceleration_fraction": self.acceleration_fraction,
            "elbow_band_deg": float(rad_to_deg(self.elbow_band_rad)),
            "elbow": ELBOW_ASSUMPTION,
            "pose_elbow": elbow,
            **({} if self.branch_margin is None else {"branch_margin": self.branch_margin.to_json()}),
            "ends_at_deg": None
            if self.end_rad is None
            else dict(zip(self.limb_joint_names, rad_to_deg(self.end_rad).tolist(), strict=True)),
            "resolution_deg": float(rad_to_deg(self.resolution_rad)),
            "n_waypoints": int(self.t_s.size),
            "measurer_branch": self.branch,
            "home_deg": dict(zip(self.limb_joint_names, rad_to_deg(self.home_rad).tolist(), strict=True)),
            "measurer_start_deg": dict(
                zip(self.measurer_joint_names, rad_to_deg(self.measurer_start_rad).tolist(), strict=True)
            ),
            "bolt_at": {
                "frame": "tool (foot) pose in the measurer's base, KUKA X Y Z [mm] A B C [deg]",
                "x": float(xyz[0]),
                "y": float(xyz[1]),
                "z": float(xyz[2]),
                "a": float(abc[0]),
                "b": float(abc[1]),
                "c": float(abc[2]),
            },
            "transitions": [
                {
                    "from": int(a),
                    "to": int(b),
                    "time_s": float(t),
                    "min_clearance_mm": clear(c),
                    "min_measurer_margin_deg": float(rad_to_deg(m)),
                    "via_poses": int(v),
                }
                for a, b, t, c, m, v in zip(
                    self.move_from,
                    self.move_to,
                    self.move_time_s,
                    self.move_min_clearance_m,
                    self.move_min_margin_rad,
                    self.move_n_via,
                    strict=True,
                )
            ],
            "D_efficiency_selected": self.d_efficiency_selected,
            "D_efficiency_session": self.d_efficiency_session,
            "D_efficiency_cost": self.d_efficiency_cost,
            "swaps": [{"pose": int(p), "why": w} for p, w in self.swaps],
            "dropped": [{"pose": str(p), "why": w} for p, w in self.dropped],
            "warnings": list(self.warnings),
            "notes": list(self.notes),
            "transitions_checked": self.transitions_checked,
            "units": {"pose ids": "0 = home, 1..k the poses of plan.csv in measuring order, k + 1 the end of a "
                      "resumed session"},
        }
