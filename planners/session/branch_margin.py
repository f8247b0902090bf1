"""The measurer's branch margin along a session: how far its branch joints stay from a branch change.

The closed form's branch is the signs of the shoulder, elbow and wrist joints
(the iiwa's a2, a4, a6: :data:`~optcal.planners.session.session_arm.BRANCH_JOINTS`).
Where one of them passes 0 the iiwa following the foot may leave the branch the
plan tracks (its neighbours race there: a5 and a7 about a6 = 0), so every
waypoint keeps them ``[plan] branch_margin_deg`` from 0
(:meth:`~optcal.planners.session.session_arm.SessionArm.evaluate`), on the model and on
every prior corner. :func:`branch_margin` states what a session keeps: the least
over its timed waypoints, on the model and on the corners' robots (the measurer
at the same elbow angle), and where.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optcal.files.json_document import JsonObject
from optcal.files.units import rad_to_deg
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.pool.prior_corners import PriorCorners, prior_corners
from optcal.planners.session.session_arm import BRANCH_JOINTS, SessionArm

__all__ = ["BranchMargin", "branch_margin"]


@dataclass(frozen=True)
class BranchMargin:
    """What a session keeps from the measurer's branch changes.

    Attributes:
        required_rad: ``[plan] branch_margin_deg`` [rad].
        least_rad: the least ``min(|a2|, |a4|, |a6|)`` over the session's waypoints on the model [rad].
        least_at_corners_rad: the same over the model and the prior corners' robots [rad] (None: no corners).
        at_s: when the least (of either) occurs [s from the start].
        joint: the measurer joint it occurs at (e.g. ``"a4"``).
        corners: the prior corners the moves were held on.
    """

    required_rad: float
    least_rad: float
    least_at_corners_rad: float | None
    at_s: float
    joint: str
    corners: PriorCorners

    def to_json(self) -> JsonObject:
        return {
            "required_deg": float(rad_to_deg(self.required_rad)),
            "least_deg": float(rad_to_deg(self.least_rad)),
            "least_at_prior_corners_deg": None
            if self.least_at_corners_rad is None
            else float(rad_to_deg(self.least_at_corners_rad)),
            "at_s": self.at_s,
            "joint": self.joint,
            "prior_corners": self.corners.to_json(),
        }

    def summary(self) -> str:
        """One line for the terminal."""
        corners = "" if self.least_at_corners_rad is None else (
            f", {float(rad_to_deg(self.least_at_corners_rad)):.1f} deg on {self.corners.n_corners} prior corners "
            f"({self.corners.k:g} prior stds)")
        return (f"least branch margin {float(rad_to_deg(self.least_rad)):.1f} deg ({self.joint} at "
                f"{self.at_s:.0f} s; required {float(rad_to_deg(self.required_rad)):g}){corners}")


def branch_margin(arm: SessionArm, t_s: np.ndarray, q_leg_rad: np.ndarray, q_arm_rad: np.ndarray) -> BranchMargin:
    """The :class:`BranchMargin` of a session's waypoints: times (W,) [s], limb (W, n) and measurer (W, 7) [rad]."""
    per_joint = np.abs(q_arm_rad[:, BRANCH_JOINTS])
    psi = arm.arm.arm_angle(q_arm_rad)
    for corner in arm.corners:
        per_joint = np.minimum(per_joint, np.abs(corner.solve(q_leg_rad, psi)[:, BRANCH_JOINTS]))
    per_joint = np.nan_to_num(per_joint, nan=0.0)  # a corner without a solution there: no margin
    w, j = np.unravel_index(int(np.argmin(per_joint)), per_joint.shape)
    nominal = float(np.min(np.abs(q_arm_rad[:, BRANCH_JOINTS])))
    names = arm.setup.planning_measurer().joint_names
    return BranchMargin(
        required_rad=plan_settings(arm.setup).branch_margin_rad,
        least_rad=nominal,
        least_at_corners_rad=float(per_joint.min()) if arm.corners else None,
        at_s=float(t_s[w]),
        joint=names[BRANCH_JOINTS[int(j)]],
        corners=prior_corners(arm.setup, plan_settings(arm.setup).robust_k),
    )
