"""The shared workspace: leg poses the measuring arm can follow within its limits, bodies clear.

For each candidate leg configuration q:
1. the flange target ``T_world_base · T_robot(q) · T_foot_tool · T_tcp^-1``
   (world = the measurer's base) must be reachable within the measurer's hard
   limits minus ``measurer_margin`` (closed form swept over the elbow angle for
   spherical-shoulder/wrist arms like the iiwa, numeric IK otherwise); the
   measurer configuration with the most margin is kept;
2. the leg, the measurer (at that configuration) and the setup's obstacles
   keep ``clearance`` between their capsule hulls; pairs next to the
   foot/flange contact (at most two joints apart around the closed loop) are
   excluded;
3. optionally, the measurer's manipulability ``sqrt(det(J J^T))`` stays above
   ``[plan] min_manipulability`` (away from its singularities).
Vectorised, in chunks, with an optional progress callback.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.files.setup_file import Setup
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk, fk_jacobian
from optcal.kinematics.rigid_motion import inverse_transform
from optcal.planners.clearance.capsule_clearance import min_clearance, world_capsules
from optcal.planners.clearance.capsule_model import CapsuleModel, capsules_for
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.reachability.measurer import check_reachability_backend, measurer_reachability
from optcal.planners.reachability.reachability import REASONS

__all__ = ["REASON_WORDS", "Feasibility", "contact_pairs", "shared_workspace"]

REASON_WORDS = {
    "ok": "feasible",
    "out of reach": "the measurer cannot reach the limb's tip",
    "joint limits": "the measurer would pass its joint limits (minus margin)",
    "singularity": "the measurer would be too close to a singularity (manipulability below the floor)",
    "leg-measurer clearance": "the leg and the measurer come closer than the clearance",
    "obstacle clearance": "a body comes closer than the clearance to an obstacle",
    "prior corner": "feasible on the nominal model but not on every robot the setup's prior allows ([plan] robust_k)",
}


@dataclass(frozen=True)
class Feasibility:
    """Which candidates lie in the shared workspace.

    Attributes:
        ok: (N,) feasible.
        q_measurer_rad: (N, n_measurer) measurer configuration with most margin (NaN where unreachable).
        measurer_margin_rad: (N,) that configuration's distance to the measurer's limits.
        clearance_m: (N,) smallest surface distance between bodies (inf where not checked).
        reason: (N,) why a candidate failed (keys of :data:`REASON_WORDS`).
        method: how reachability was decided.
        clearance_checked: whether capsule models were available for both bodies.
        seconds: wall time.
    """

    ok: np.ndarray
    q_measurer_rad: np.ndarray
    measurer_margin_rad: np.ndarray
    clearance_m: np.ndarray
    reason: np.ndarray
    method: str
    clearance_checked: bool
    seconds: float

    def counts(self) -> dict[str, int]:
        """How many candidates ended for each reason."""
        return dict(Counter(self.reason.tolist()))


CONTACT_JOINTS = 2
_REASON_WORDS_BY_CODE = np.array([REASONS[k] for k in range(max(REASONS) + 1)], dtype=object)  # code -> word


def contact_pairs(
    leg_caps: CapsuleModel, arm_caps: CapsuleModel, leg: Chain, arm: Chain
) -> set[tuple[int, int]]:
    """Capsule pairs next to the foot/flange contact, excluded from the clearance check.

    The limb's tip and the measurer's flange are bolted together, which closes a
    kinematic loop. Pairs at most ``CONTACT_JOINTS`` joints apart around that loop
    (e.g. the foot and flange; the shank, whose end is the ankle centre, and the
    flange) touch by construction and are not checked.
    """
    pairs = set()
    for k, link in enumerate(leg.link_names):
        for m, arm_link in enumerate(arm.link_names):
            if (leg.n_joints - k) + (arm.n_joints - m) <= CONTACT_JOINTS:
                for i in leg_caps.indices_of(link) if link in leg_caps.links else []:
                    for j in arm_caps.indices_of(arm_link) if arm_link in arm_caps.links else []:
                        pairs.add((int(i), int(j)))
    return pairs




def shared_workspace(
    setup: Setup,
    q_rad: npt.ArrayLike,
    chunk_size: int = 20000,
    progress: Callable[[int, int], None] | None = None,
    backend: str = "numpy",
) -> Feasibility:
    """Feasibility of leg configurations ``q_rad`` (N, n) [rad] in the setup's shared workspace.

    backend: the closed-form reachability's, ``"numpy"`` (default) or ``"torch"``
    (:func:`optcal.planners.reachability.measurer.measurer_reachability`; the same verdicts, torch optional);
    a measurer outside the closed form's class uses numeric IK either way.
    """
    check_reachability_backend(backend)
    arm = setup.planning_measurer()
    T_world_base, T_foot_tool = setup.planning_frames()
    t0 = time.perf_counter()
    leg, plan = setup.chain, plan_settings(setup)
    q = np.asarray(q_rad, dtype=float)
    N = q.shape[0]
    leg_caps, arm_caps = capsules_for(leg.name), capsules_for(arm.name)
    check = plan.clearance_m > 0 and leg_caps is not None and arm_caps is not None
    exclude: set[tuple[int, int]] = set()
    if check and leg_caps is not None and arm_caps is not None:
        exclude = contact_pairs(leg_caps, arm_caps, leg, arm)
    obstacles = plan.obstacles
    ok = np.zeros(N, bool)
    q_arm = np.full((N, arm.n_joints), np.nan)
    margin = np.full(N, -np.inf)
    clearance = np.full(N, np.inf)
    reason = np.empty(N, dtype=object)
    T_tcp_inv = inverse_transform(plan.T_flange_tcp)
    method = ""
    for start in range(0, N, chunk_size):
        sl = slice(start, min(start + chunk_size, N))
        T_target = T_world_base @ fk(leg, q[sl]) @ T_foot_tool @ T_tcp_inv
        reach, method = measurer_reachability(
            arm, T_target, arm.lower_rad, arm.upper_rad, margin_rad=plan.measurer_margin_rad, backend=backend
        )
        q_arm[sl], margin[sl] = reach.q_rad, reach.margin_rad
        reason[sl] = _REASON_WORDS_BY_CODE[reach.reason]
        if plan.min_manipulability > 0 and reach.ok.any():
            rows = np.flatnonzero(reach.ok)
            J = fk_jacobian(arm, reach.q_rad[rows])[1]
            w = np.sqrt(np.clip(np.linalg.det(J @ np.swapaxes(J, 1, 2)), 0.0, None))
            low = rows[w < plan.min_manipulability]
            reason[start + low] = "singularity"
            reach.ok[low] = False
        good = np.flatnonzero(reach.ok) + start
        if check and leg_caps is not None and arm_caps is not None and good.size:
            legs = world_capsules(leg_caps, leg, T_world_base, q[good])
            arms = world_capsules(arm_caps, arm, np.eye(4), q_arm[good])
            c_body = min_clearance(legs, leg_caps.radius_m, arms, arm_caps.radius_m, exclude=exclude)
            dist = c_body.distance_m.copy()
            why = np.where(dist < plan.clearance_m, "leg-measurer clearance", "ok").astype(object)
            if len(obstacles):
                for caps, r in ((legs, leg_caps.radius_m), (arms, arm_caps.radius_m)):
                    c_obs = min_clearance(caps, r, obstacles.segments_m, obstacles.radius_m)
                    hit = (c_obs.distance_m < plan.clearance_m) & (why == "ok")
                    why[hit] = "obstacle clearance"
                    dist = np.minimum(dist, c_obs.distance_m)
            clearance[good] = dist
            reason[good] = why
        ok[sl] = reason[sl] == "ok"
        if progress is not None:
            progress(min(start + chunk_size, N), N)
    return Feasibility(
        ok, q_arm, margin, clearance, reason.astype(str), method, check, time.perf_counter() - t0
    )
