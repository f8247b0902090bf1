"""The measurer of a session: one IK branch of its closed form, following the foot, checked at each waypoint.

The measurer's flange is bolted to the limb's foot; in zero-impedance mode it
follows with one continuous configuration on one branch (shoulder, elbow and
wrist signs) of :mod:`optcal.planners.reachability.spherical_arm_ik`, the elbow
angle psi being its free parameter. :class:`SessionArm` holds what is fixed for
a session (the setup, the branch, the resolution, both robots' usable speeds
and accelerations, the elbow band, the joint offsets of the model the foot
pose is computed on) and evaluates waypoints: the measurer's margin to its
limits, the limb's limits, and the body clearance (capsules of
:mod:`optcal.planners.clearance`, the contact pairs excluded as in
:mod:`optcal.planners.pool.shared_workspace`, and the obstacles).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError, ModelError, SetupError
from optcal.files.setup_file import Setup
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import inverse_transform
from optcal.option_words import option
from optcal.planners.clearance.capsule_clearance import min_clearance, world_capsules
from optcal.planners.clearance.capsule_model import CapsuleModel, capsules_for
from optcal.planners.plan.plan_settings import PlanSettings, plan_settings
from optcal.planners.pool.prior_corners import corner_setup, prior_corners
from optcal.planners.pool.shared_workspace import contact_pairs
from optcal.planners.reachability.ik_vectors import wrap_angle
from optcal.planners.reachability.spherical_arm_ik import PreparedPoses, SphericalArm

if TYPE_CHECKING:
    from optcal.planners.session.session_settings import SessionSettings

__all__ = [
    "Bodies",
    "SessionArm",
    "body_clearance",
    "branch_of",
    "branch_solution",
    "closed_form",
    "leg_capsules",
    "prepare_targets",
    "session_arm",
    "wrap_angle",
]


BRANCH_JOINTS = [1, 3, 5]
"""The joints whose signs name the closed form's branch (shoulder, elbow, wrist: the iiwa's a2, a4, a6)."""

Bodies = tuple[PlanSettings, CapsuleModel | None, CapsuleModel | None, set[tuple[int, int]]]
"""``(plan settings, leg capsules, measurer capsules, excluded pairs)``; the capsules None when unchecked."""

LegsAt = Callable[[np.ndarray], np.ndarray | None]
"""``legs(rows)``: the limb's capsules (len(rows), K, 2, 3) [m] at rows of a batch of waypoints."""


@dataclass(frozen=True, eq=False)
class SessionArm:
    """Everything fixed for a session: the setup's chains, frames, limits and the measurer's branch.

    Attributes:
        setup: the setup.
        arm: the measurer in closed form.
        branch: ``4 * elbow + 2 * shoulder + wrist`` (see :mod:`.spherical_arm_ik`).
        resolution_rad: largest joint step between waypoints [rad].
        speed_rad_s: (n_leg + 7,) usable joint speeds (limits times the speed fraction) [rad/s].
        acceleration_rad_s2: (n_leg + 7,) usable joint accelerations [rad/s²] (None: speed-only times).
        band_rad: how far the elbow angle may stray from the planned one [rad] (0: the plan only).
        offset_rad: (n_leg,) joint offsets added to the limb's readings for the foot pose (the
            calibration's estimate; None: the nominal, zero).
        corners: the same measurer on the prior corners' robots
            (:mod:`optcal.planners.pool.prior_corners`): :meth:`evaluate` also holds each waypoint on
            every one of them, the measurer at the same elbow angle (none: the model only).
    """

    setup: Setup
    arm: SphericalArm
    branch: int
    resolution_rad: float
    speed_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray | None = None
    band_rad: float = 0.0
    offset_rad: np.ndarray | None = None
    corners: tuple[SessionArm, ...] = ()

    @property
    def n_leg(self) -> int:
        return self.setup.chain.n_joints

    @functools.cached_property
    def bodies(self) -> Bodies:
        """The setup's plan settings and capsule models, read once (see :func:`body_clearance`)."""
        return _bodies(self.setup)

    def flange_targets(self, q_leg_rad: np.ndarray) -> np.ndarray:
        """Measurer flange poses (K, 4, 4) [m] that follow the foot at limb configurations (K, n)."""
        s, p = self.setup, self.bodies[0]
        q = q_leg_rad if self.offset_rad is None else q_leg_rad + self.offset_rad
        T_world_base, T_foot_tool = s.planning_frames()
        return T_world_base @ fk(s.chain, q) @ T_foot_tool @ inverse_transform(p.T_flange_tcp)

    def solve(self, q_leg_rad: np.ndarray, psi_rad: np.ndarray) -> np.ndarray:
        """Measurer configurations (K, 7) [rad] on :attr:`branch` at elbow angles psi (K,); NaN: none."""
        T = self.flange_targets(q_leg_rad)
        return branch_solution(self.arm, T, self.branch, psi_rad)

    def evaluate(
        self, q_leg_rad: np.ndarray, q_arm_rad: np.ndarray, legs: LegsAt | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per row (K,): measurer margin [rad], body clearance [m] and the failure reason ("ok").

        ``legs(rows)``: the limb's capsules (:func:`leg_capsules`) at those rows of ``q_leg_rad``,
        when they are kept (the same numbers; computed here when not given)."""
        setup = self.setup
        K = q_leg_rad.shape[0]
        margin, reason = self.limit_reasons(q_leg_rad, q_arm_rad)
        clearance = np.full(K, np.inf)
        rows = np.flatnonzero(reason == "ok")
        if rows.size:
            q_body = q_leg_rad[rows] if self.offset_rad is None else q_leg_rad[rows] + self.offset_rad
            caps = None if legs is None else legs(rows)
            clearance[rows], why = body_clearance(setup, q_body, q_arm_rad[rows], self.bodies, caps)
            reason[rows] = why
        if self.corners:
            _at_corners(self, q_leg_rad, q_arm_rad, margin, clearance, reason)
        return margin, clearance, reason

    def limit_reasons(self, q_leg_rad: np.ndarray, q_arm_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The clearance-free part of :meth:`evaluate` on the model: per row (K,), the measurer margin
        [rad] and the reason ("ok" where reach, both arms' limits and the branch margin hold)."""
        plan = self.bodies[0]
        leg, meas = self.setup.chain, self.setup.planning_measurer()
        K = q_leg_rad.shape[0]
        lo, hi = meas.lower_rad, meas.upper_rad
        solved = np.all(np.isfinite(q_arm_rad), axis=1)
        with np.errstate(invalid="ignore"):
            margin = np.min(np.minimum(q_arm_rad - lo, hi - q_arm_rad), axis=1)
        margin = np.where(solved, margin, -np.inf)
        tol = 1e-12
        leg_out = np.any((q_leg_rad < leg.lower_rad - tol) | (q_leg_rad > leg.upper_rad + tol), axis=1)
        code = np.zeros(K, np.intp)  # index into LIMIT_REASONS: a later reason overrides an earlier one
        code[leg_out] = 1
        with np.errstate(invalid="ignore"):
            near_branch = np.min(np.abs(q_arm_rad[:, BRANCH_JOINTS]), axis=1) < plan.branch_margin_rad - tol
        code[near_branch] = 2
        code[margin < plan.measurer_margin_rad - tol] = 3
        code[~solved] = 4
        return margin, LIMIT_REASONS[code]

    def branch_margin_rad(self, q_arm_rad: np.ndarray) -> np.ndarray:
        """(K,) the least of the branch joints' distances to 0 [rad] (NaN where unsolved)."""
        return np.min(np.abs(q_arm_rad[:, BRANCH_JOINTS]), axis=1)


LIMIT_REASONS = np.array(["ok", "leg joint limits", "branch margin", "joint limits", "out of reach"], dtype=object)
"""The reasons of :meth:`SessionArm.limit_reasons`, each overriding those before it where both hold."""

CORNER = " at a prior corner"
"""Suffix of a waypoint's reason when it fails on a prior corner's robot, not on the model."""


def _at_corners(
    arm: SessionArm, q_leg: np.ndarray, q_arm: np.ndarray, margin: np.ndarray, clearance: np.ndarray,
    reason: np.ndarray,
) -> None:
    """Hold the waypoints still "ok" on every corner of ``arm`` at the same elbow angle; the least margin
    and clearance and the corner's reason (with :data:`CORNER`) written into the arrays in place."""
    psi = np.full(q_leg.shape[0], np.nan)
    rows = np.flatnonzero(reason == "ok")
    if rows.size:
        psi[rows] = arm.arm.arm_angle(q_arm[rows])  # the rows still ok have a solution
    for corner in arm.corners:
        rows = np.flatnonzero(reason == "ok")
        if rows.size == 0:
            return
        m, c, why = corner.evaluate(q_leg[rows], corner.solve(q_leg[rows], psi[rows]))
        margin[rows], clearance[rows] = np.minimum(margin[rows], m), np.minimum(clearance[rows], c)
        bad = why != "ok"
        reason[rows[bad]] = [f"{w}{CORNER}" for w in why[bad]]


def branch_solution(
    arm: SphericalArm, T_base_flange: npt.ArrayLike | None, branch: int, psi_rad: npt.ArrayLike,
    prepared: PreparedPoses | None = None,
) -> np.ndarray:
    """The closed-form solution (K, 7) [rad] on one branch at one elbow angle per target (K,).

    ``branch = 4 * elbow + 2 * shoulder + wrist``; NaN rows where the branch has no
    solution (target out of reach). ``prepared``: the targets' psi-independent data
    (:func:`prepare_targets`, of both elbow branches or of this branch's), when already computed (the
    same numbers; the targets may then be None).
    """
    psi = np.asarray(psi_rad, dtype=float)
    elbow, shoulder, wrist = branch // 4, (branch // 2) % 2, branch % 2
    prep = prepared
    if prep is None:
        if T_base_flange is None:
            raise ArgumentError("T_base_flange", "is needed when no prepared targets are given")
        prep = prepare_targets(arm, T_base_flange, branch)
    K = prep.q4.shape[0]
    rows = np.arange(K)
    q4, sh, wr = arm._element_angles(prep, rows, np.full(K, elbow if prep.q4.shape[1] == 2 else 0), psi)
    q = np.stack([t[shoulder] for t in sh] + [q4] + [t[wrist] for t in wr], axis=1)
    return wrap_angle(q)


def prepare_targets(arm: SphericalArm, T_base_flange: npt.ArrayLike, branch: int | None = None) -> PreparedPoses:
    """The psi-independent data of flange targets (K, 4, 4) [m] for :func:`branch_solution`, of both
    elbow branches or only ``branch``'s (the same numbers; row by row: a row's do not depend on the others)."""
    T = np.asarray(T_base_flange, dtype=float)
    if branch is None:
        return arm._prepare(T)
    with np.errstate(invalid="ignore", divide="ignore"):
        q4, v0 = arm._elbow_angles(T)
    return arm._prepare(T, (q4[:, [branch // 4]], v0))


def _bodies(setup: Setup) -> Bodies:
    """The setup's :data:`Bodies`."""
    leg, meas, plan = setup.chain, setup.planning_measurer(), plan_settings(setup)
    leg_caps, arm_caps = capsules_for(leg.name), capsules_for(meas.name)
    if not (plan.clearance_m > 0 and leg_caps is not None and arm_caps is not None):
        return plan, None, None, set()
    return plan, leg_caps, arm_caps, contact_pairs(leg_caps, arm_caps, leg, meas)


def leg_capsules(session: SessionArm, q_leg_rad: np.ndarray) -> np.ndarray | None:
    """The limb's capsules (K, L, 2, 3) [m] in the world at its configurations (K, n) [rad] (the
    session's joint offsets added), as :func:`body_clearance` places them; None when unchecked."""
    setup, leg_caps = session.setup, session.bodies[1]
    if leg_caps is None or session.bodies[2] is None:
        return None
    q = q_leg_rad if session.offset_rad is None else q_leg_rad + session.offset_rad
    return world_capsules(leg_caps, setup.chain, setup.planning_frames()[0], q)


def body_clearance(
    setup: Setup, q_leg_rad: np.ndarray, q_arm_rad: np.ndarray, bodies: Bodies | None = None,
    legs: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Smallest surface distance (K,) [m] between leg, measurer and obstacles, and the reason (K,).

    The same bodies, contact exclusions and obstacles as :func:`optcal.planners.pool.shared_workspace.shared_workspace`;
    ``inf`` and "ok" everywhere when the setup checks no clearance. ``bodies``: the setup's capsules
    as :attr:`SessionArm.bodies` holds them (read from the model files when not given); ``legs``:
    the limb's capsules at ``q_leg_rad`` (:func:`leg_capsules`) when already placed.
    """
    leg, meas = setup.chain, setup.planning_measurer()
    plan, leg_caps, arm_caps, exclude = _bodies(setup) if bodies is None else bodies
    K = q_leg_rad.shape[0]
    why = np.full(K, "ok", dtype=object)
    if leg_caps is None or arm_caps is None:
        return np.full(K, np.inf), why
    if legs is None:
        legs = world_capsules(leg_caps, leg, setup.planning_frames()[0], q_leg_rad)
    arms = world_capsules(arm_caps, meas, np.eye(4), q_arm_rad)
    dist = min_clearance(legs, leg_caps.radius_m, arms, arm_caps.radius_m, exclude=exclude).distance_m.copy()
    why[dist < plan.clearance_m] = "leg-measurer clearance"
    obstacles = plan.obstacles
    if len(obstacles):
        for caps, r in ((legs, leg_caps.radius_m), (arms, arm_caps.radius_m)):
            d = min_clearance(caps, r, obstacles.segments_m, obstacles.radius_m).distance_m
            why[(d < plan.clearance_m) & (why == "ok")] = "obstacle clearance"
            dist = np.minimum(dist, d)
    return dist, why


def closed_form(setup: Setup) -> SphericalArm:
    """The setup's measurer in closed form; a SetupError naming the fix when it is not of that class."""
    try:
        return SphericalArm.from_chain(setup.planning_measurer())
    except ModelError as err:
        raise SetupError(
            f"{setup.path}: the session check tracks the measurer's closed-form IK, which this measurer "
            f"does not have ({err}); use a spherical-shoulder, spherical-wrist arm such as iiwa14, or plan "
            f"the poses alone ({option('session', False)})"
        ) from None


def session_arm(
    setup: Setup, settings: SessionSettings, branch: int, offset_rad: npt.ArrayLike | None = None
) -> SessionArm:
    """The :class:`SessionArm` of a setup's ``[session]`` settings
    (:class:`~optcal.planners.session.session_settings.SessionSettings`) on one branch, with the
    setup's prior corners (``[plan] robust_k``, :mod:`optcal.planners.pool.prior_corners`)."""
    offset = None if offset_rad is None else np.asarray(offset_rad, dtype=float)
    fields = (closed_form(setup), int(branch), settings.resolution_rad, settings.usable_speed_rad_s,
              settings.usable_acceleration_rad_s2, settings.elbow_band_rad)
    pc = prior_corners(setup, plan_settings(setup).robust_k)
    base = np.zeros(setup.chain.n_joints) if offset is None else offset
    corners = tuple(
        SessionArm(corner_setup(setup, pc.names, pc.theta[c]), *fields, base + pc.offsets_rad(setup, c))
        for c in range(pc.n_corners)
    )
    return SessionArm(setup, *fields, offset, corners)


def branch_of(arm: SphericalArm, q_arm_rad: npt.ArrayLike) -> tuple[int, float]:
    """``(branch, psi)`` of a measurer configuration (7,) [rad]: the branch whose closed form at
    the configuration's elbow angle gives it back (a measured a1..a7 names the bolt-up's branch)."""
    q = np.asarray(q_arm_rad, dtype=float).reshape(1, 7)
    psi = float(arm.arm_angle(q)[0])
    T = fk(arm.chain, q)
    err = [
        np.nan_to_num(np.abs(wrap_angle(branch_solution(arm, T, b, [psi]) - q)).max(), nan=np.inf) for b in range(8)
    ]
    return int(np.argmin(err)), psi
