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
Vectorised, in chunks, with an optional progress callback; a large pool's candidates are shared
between the cores (forked workers: each row's verdict is computed on its own, so the verdicts are
bit for bit those of one process).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.files.setup_file import Setup
from optcal.forked_calls import call_all, idle_cores
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk, fk_jacobian
from optcal.kinematics.rigid_motion import inverse_transform
from optcal.planners.clearance.capsule_clearance import min_clearance, world_capsules
from optcal.planners.clearance.capsule_model import CapsuleModel, capsules_for
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.reachability.measurer import (
    CLOSED_FORM_METHOD,
    check_reachability_backend,
    measurer_reachability,
    reachability_method,
)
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
_REASONS = tuple(k for k in REASON_WORDS if k != "prior corner")  # a verdict's reason codes -> their keys
_FROM_REACH = np.array([_REASONS.index(REASONS[k]) for k in range(max(REASONS) + 1)], dtype=np.int8)
_OK, _SINGULAR, _BODIES, _OBSTACLE = (
    _REASONS.index(k) for k in ("ok", "singularity", "leg-measurer clearance", "obstacle clearance")
)


def _reason_keys(codes: np.ndarray) -> np.ndarray:
    """The reason codes' keys, a string array as wide as the longest key among them."""
    used, where = np.unique(codes, return_inverse=True)
    return np.array([_REASONS[c] for c in used.tolist()], dtype=str)[where.reshape(-1)]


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


@dataclass(frozen=True)
class _Bodies:
    """What every candidate's verdict needs of the setup: the measurer, the frames, the settings, the capsules."""

    setup: Setup
    backend: str
    leg_caps: CapsuleModel | None
    arm_caps: CapsuleModel | None
    exclude: set[tuple[int, int]]

    @classmethod
    def of(cls, setup: Setup, backend: str) -> _Bodies:
        leg, arm = setup.chain, setup.planning_measurer()
        leg_caps, arm_caps = capsules_for(leg.name), capsules_for(arm.name)
        if plan_settings(setup).clearance_m > 0 and leg_caps is not None and arm_caps is not None:
            return cls(setup, backend, leg_caps, arm_caps, contact_pairs(leg_caps, arm_caps, leg, arm))
        return cls(setup, backend, None, None, set())  # the bodies are not checked


Verdicts = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]
"""``(ok, q_measurer_rad, margin_rad, clearance_m, reason (codes), method)`` of some candidates."""


def _verdicts(bodies: _Bodies, q: np.ndarray) -> Verdicts:
    """The shared-workspace verdicts of candidates ``q`` (N, n) [rad], each row on its own: the numbers of
    a row do not depend on the rows beside it (the closed form's; the numeric IK draws its seeds per call)."""
    setup, plan, leg, arm = bodies.setup, plan_settings(bodies.setup), bodies.setup.chain, bodies.setup.planning_measurer()
    T_world_base, T_foot_tool = setup.planning_frames()
    N = q.shape[0]
    clearance = np.full(N, np.inf)
    T_target = T_world_base @ fk(leg, q) @ T_foot_tool @ inverse_transform(plan.T_flange_tcp)
    reach, method = measurer_reachability(
        arm, T_target, arm.lower_rad, arm.upper_rad, margin_rad=plan.measurer_margin_rad, backend=bodies.backend
    )
    reason = _FROM_REACH[reach.reason]
    if plan.min_manipulability > 0 and reach.ok.any():
        rows = np.flatnonzero(reach.ok)
        J = fk_jacobian(arm, reach.q_rad[rows])[1]
        w = np.sqrt(np.clip(np.linalg.det(J @ np.swapaxes(J, 1, 2)), 0.0, None))
        low = rows[w < plan.min_manipulability]
        reason[low] = _SINGULAR
        reach.ok[low] = False
    good = np.flatnonzero(reach.ok)
    leg_caps, arm_caps = bodies.leg_caps, bodies.arm_caps
    if leg_caps is not None and arm_caps is not None and good.size:
        legs = world_capsules(leg_caps, leg, T_world_base, q[good])
        arms = world_capsules(arm_caps, arm, np.eye(4), reach.q_rad[good])
        dist = min_clearance(legs, leg_caps.radius_m, arms, arm_caps.radius_m, exclude=bodies.exclude).distance_m.copy()
        why = np.where(dist < plan.clearance_m, _BODIES, _OK).astype(np.int8)
        if len(plan.obstacles):
            for caps, r in ((legs, leg_caps.radius_m), (arms, arm_caps.radius_m)):
                c_obs = min_clearance(caps, r, plan.obstacles.segments_m, plan.obstacles.radius_m)
                why[(c_obs.distance_m < plan.clearance_m) & (why == _OK)] = _OBSTACLE
                dist = np.minimum(dist, c_obs.distance_m)
        clearance[good] = dist
        reason[good] = why
    return reason == _OK, reach.q_rad, reach.margin_rad, clearance, reason, method


SPLIT_MIN = 4096
"""Candidates from which the closed form's verdicts are shared between the cores (forked workers):
fewer cost less than a fork."""


def _rounds(bodies: _Bodies, N: int, chunk_size: int, cores: int) -> list[list[slice]]:
    """The candidates' parts, in rounds computed at once (one part a core): ``chunk_size`` rows each
    where the verdicts stay in this process (one core, few candidates, torch, the numeric IK: its
    seeds are drawn per part), else the rows shared evenly between the cores, at most ``chunk_size`` a part."""
    arm = bodies.setup.planning_measurer()
    shared = cores > 1 and N >= SPLIT_MIN and reachability_method(arm, bodies.backend) == CLOSED_FORM_METHOD
    size = min(chunk_size, -(-N // cores)) if shared else chunk_size
    parts = [slice(start, min(start + size, N)) for start in range(0, N, size)]
    per_round = cores if shared else 1
    return [parts[k : k + per_round] for k in range(0, len(parts), per_round)]


def shared_workspace(
    setup: Setup,
    q_rad: npt.ArrayLike,
    chunk_size: int = 20000,
    progress: Callable[[int, int], None] | None = None,
    backend: str = "numpy",
    workers: int | None = None,
) -> Feasibility:
    """Feasibility of leg configurations ``q_rad`` (N, n) [rad] in the setup's shared workspace.

    backend: the closed-form reachability's, ``"numpy"`` (default) or ``"torch"``
    (:func:`optcal.planners.reachability.measurer.measurer_reachability`; the same verdicts, torch optional);
    a measurer outside the closed form's class uses numeric IK either way. ``workers``: the processes
    that share the closed form's candidates (:func:`optcal.forked_calls.call_all`; default: one an
    idle core, :func:`optcal.forked_calls.idle_cores`; the verdicts are the same whatever the
    number, bit for bit); the others are checked here, ``chunk_size`` at a time.
    """
    check_reachability_backend(backend)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1):
        raise ArgumentError("workers", f"must be a whole number of processes >= 1 (or None: one a core), got {workers!r}")
    t0 = time.perf_counter()
    q = np.asarray(q_rad, dtype=float)
    N = q.shape[0]
    bodies = _Bodies.of(setup, backend)
    cores = idle_cores() if workers is None else int(workers)
    done: list[Verdicts] = []
    for parts in _rounds(bodies, N, chunk_size, cores):
        done += call_all([partial(_verdicts, bodies, q[sl]) for sl in parts], workers=len(parts))
        if progress is not None:
            progress(parts[-1].stop, N)
    arm = setup.planning_measurer()
    if not done:
        done = [(np.zeros(0, bool), np.full((0, arm.n_joints), np.nan), np.full(0, -np.inf), np.full(0, np.inf),
                 np.zeros(0, np.int8), "")]
    ok, q_arm, margin, clearance, reason = (np.concatenate([d[k] for d in done]) for k in range(5))
    return Feasibility(
        ok, q_arm, margin, clearance, _reason_keys(reason), done[-1][5], bodies.leg_caps is not None,
        time.perf_counter() - t0,
    )
