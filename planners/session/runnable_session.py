"""A session the lab can run: the poses in order, every move checked, the robots' paths timed.

:class:`RunnableSession` is what :mod:`.session_chaining` builds and
:mod:`.session_export` writes: the measurer's branch and start configuration
(set before the flange is bolted to the foot), the foot pose to bolt at, the
continuous measurer configuration at every pose and waypoint, each move's
time, least clearance and least measurer margin, and what the chaining cost
in D-efficiency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optcal.errors import OptcalError
from optcal.files.units import m_to_mm, matrix_to_kuka_abc_deg, rad_to_deg

__all__ = ["RunnableSession", "SessionError"]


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
        d_efficiency_selected, d_efficiency_session: D-efficiency of the selected design and of
            the chained one (None when not planned from a pool).
        swaps: (pose id, reason) of the poses the chaining replaced.
        transitions_checked: moves checked while chaining; check_seconds: their wall time.
    """

    limb_joint_names: tuple
    measurer_joint_names: tuple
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
    swaps: tuple = ()
    transitions_checked: int = 0
    check_seconds: float = 0.0

    @property
    def n_poses(self) -> int:
        return int(self.q_rad.shape[0])

    @property
    def total_time_s(self) -> float:
        """Moves plus dwell at every pose [s]."""
        return float(self.t_s[-1]) if self.t_s.size else 0.0

    @property
    def d_efficiency_cost(self) -> float | None:
        """What chaining cost: selected minus chained D-efficiency (fraction, >= 0 in practice)."""
        if self.d_efficiency_selected is None or self.d_efficiency_session is None:
            return None
        return self.d_efficiency_selected - self.d_efficiency_session

    def to_json(self) -> dict:
        """The ``session`` entry of ``plan.json`` (deg, mm, s)."""
        xyz = m_to_mm(self.T_world_tool_home[:3, 3])
        abc = matrix_to_kuka_abc_deg(self.T_world_tool_home[None, :3, :3])[0]

        def clear(v):
            return None if not np.isfinite(v) else float(m_to_mm(v))

        return {
            "total_time_s": self.total_time_s,
            "move_time_s": float(self.move_time_s.sum()),
            "dwell_s": self.dwell_s,
            "speed_fraction": self.speed_fraction,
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
            "transitions_checked": self.transitions_checked,
            "units": {"pose ids": "0 = home, 1..k the poses of plan.csv"},
        }
