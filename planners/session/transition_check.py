"""Transitions of a session: the measurer's IK tracked continuously along the limb's path.

The limb moves from pose ``q_a`` to pose ``q_b`` along the straight line
``q(s) = q_a + s (q_b - q_a)``, ``s`` in [0, 1], of its joint space. The
measurer (flange bolted to the foot, zero-impedance mode) follows with one
continuous configuration: the closed form of :mod:`.spherical_arm_ik` on one
fixed branch (shoulder, elbow and wrist signs) with the elbow angle moving
smoothly, ``psi(s) = psi_a + s wrap(psi_b - psi_a)`` (the planner's choice of
the redundancy). Every waypoint must keep

1. a solution on that branch (the target stays within reach),
2. the measurer within its hard limits minus ``[plan] measurer_margin_deg``,
3. the limb within its limits,
4. the bodies ``[plan] clearance_mm`` apart (capsules of :mod:`.clearance`,
   contact pairs excluded as in :mod:`.workspace`), and the obstacles too,
5. consecutive waypoints within ``resolution`` in every joint of both arms
   (the grid is refined until they are; a solution that still jumps crosses a
   singularity where the branch would change: the measurer cannot follow).

Many transitions are checked at once: every waypoint of every transition is
one row of a single batch. Transition time is the least time the speed limits
allow along the path: ``sum_k max_j |dq_j,k| / (fraction v_j)`` over waypoint
steps ``k`` and joints ``j`` of both arms (no acceleration phases).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from optcal.errors import SetupError
from optcal.files.setup_file import Setup
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import inverse_transform
from optcal.planners.clearance.capsule_clearance import min_clearance, world_capsules
from optcal.planners.clearance.capsule_model import capsules_for
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.pool.shared_workspace import REASON_WORDS
from optcal.planners.pool.shared_workspace import contact_pairs as _contact_pairs
from optcal.planners.reachability.ik_vectors import wrap_angle as _wrap
from optcal.planners.reachability.spherical_arm_ik import SphericalArm

__all__ = [
    "ELBOW_BENDS_RAD",
    "TRANSITION_REASONS",
    "SessionArm",
    "TransitionCheck",
    "Waypoints",
    "check_transitions",
    "pose_states",
    "transition_waypoints",
]

TRANSITION_REASONS = {
    **{k: v for k, v in REASON_WORDS.items() if k != "singularity"},
    "out of reach": "the measurer cannot follow the foot on its branch (out of reach)",
    "leg joint limits": "the leg would pass its joint limits",
    "branch change": ("the measurer would have to jump between IK branches (the path crosses a singularity)"),
}
"""Words of :attr:`TransitionCheck.reason`."""

_MAX_REFINE = 4  # grid refinements before a jump is called a branch change
_MAX_WAYPOINTS = 5000  # per transition: beyond, the measurer's joints race near a singularity
_MAX_GROWTH = 8  # a grid refined past this many times its first estimate is a jump
_COARSE = 5.0  # the coarse pass steps this many resolutions in the limb's joints
ELBOW_BENDS_RAD = np.deg2rad([0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0])
"""Bends c [rad] of the elbow-angle paths tried per transition (0 = straight)."""


@dataclass(frozen=True, eq=False)
class SessionArm:
    """Everything fixed for a session: the setup's chains, frames, limits and the measurer's branch.

    Attributes:
        setup: the setup.
        arm: the measurer in closed form.
        branch: ``4 * elbow + 2 * shoulder + wrist`` (see :mod:`.spherical_arm_ik`).
        resolution_rad: largest joint step between waypoints [rad].
        speed_rad_s: (n_leg + 7,) usable joint speeds (limits times the speed fraction) [rad/s].
    """

    setup: Setup
    arm: SphericalArm
    branch: int
    resolution_rad: float
    speed_rad_s: np.ndarray

    @property
    def n_leg(self) -> int:
        return self.setup.chain.n_joints

    def flange_targets(self, q_leg_rad: np.ndarray) -> np.ndarray:
        """Measurer flange poses (K, 4, 4) [m] that follow the foot at limb configurations (K, n)."""
        s, p = self.setup, plan_settings(self.setup)
        return (
            s.base.T_nominal @ fk(s.chain, q_leg_rad) @ s.tool.T_nominal @ inverse_transform(p.T_flange_tcp)
        )

    def solve(self, q_leg_rad: np.ndarray, psi_rad: np.ndarray) -> np.ndarray:
        """Measurer configurations (K, 7) [rad] on :attr:`branch` at elbow angles psi (K,); NaN: none."""
        T = self.flange_targets(q_leg_rad)
        return branch_solution(self.arm, T, self.branch, psi_rad)

    def evaluate(self, q_leg_rad: np.ndarray, q_arm_rad: np.ndarray):
        """Per row (K,): measurer margin [rad], body clearance [m] and the failure reason ("ok")."""
        setup, plan = self.setup, plan_settings(self.setup)
        leg, meas = setup.chain, setup.measurer
        K = q_leg_rad.shape[0]
        lo, hi = meas.lower_rad, meas.upper_rad
        solved = np.all(np.isfinite(q_arm_rad), axis=1)
        with np.errstate(invalid="ignore"):
            margin = np.min(np.minimum(q_arm_rad - lo, hi - q_arm_rad), axis=1)
        margin = np.where(solved, margin, -np.inf)
        tol = 1e-12
        leg_out = np.any((q_leg_rad < leg.lower_rad - tol) | (q_leg_rad > leg.upper_rad + tol), axis=1)
        reason = np.full(K, "ok", dtype=object)
        reason[leg_out] = "leg joint limits"
        reason[margin < plan.measurer_margin_rad - tol] = "joint limits"
        reason[~solved] = "out of reach"
        clearance = np.full(K, np.inf)
        rows = np.flatnonzero(reason == "ok")
        if rows.size:
            clearance[rows], why = body_clearance(setup, q_leg_rad[rows], q_arm_rad[rows])
            reason[rows] = why
        return margin, clearance, reason


def branch_solution(arm: SphericalArm, T_base_flange, branch: int, psi_rad) -> np.ndarray:
    """The closed-form solution (K, 7) [rad] on one branch at one elbow angle per target (K,).

    ``branch = 4 * elbow + 2 * shoulder + wrist``; NaN rows where the branch has no
    solution (target out of reach).
    """
    T = np.asarray(T_base_flange, dtype=float)
    psi = np.asarray(psi_rad, dtype=float)
    K = T.shape[0]
    elbow, shoulder, wrist = branch // 4, (branch // 2) % 2, branch % 2
    prep = arm._prepare(T)
    rows = np.arange(K)
    q4, sh, wr = arm._element_angles(prep, rows, np.full(K, elbow), psi)
    q = np.stack([t[shoulder] for t in sh] + [q4] + [t[wrist] for t in wr], axis=1)
    return _wrap(q)


def body_clearance(setup: Setup, q_leg_rad: np.ndarray, q_arm_rad: np.ndarray):
    """Smallest surface distance (K,) [m] between leg, measurer and obstacles, and the reason (K,).

    The same bodies, contact exclusions and obstacles as :func:`optcal.planners.pool.shared_workspace.shared_workspace`;
    ``inf`` and "ok" everywhere when the setup checks no clearance.
    """
    leg, meas, plan = setup.chain, setup.measurer, plan_settings(setup)
    K = q_leg_rad.shape[0]
    leg_caps, arm_caps = capsules_for(leg.name), capsules_for(meas.name)
    why = np.full(K, "ok", dtype=object)
    if not (plan.clearance_m > 0 and leg_caps is not None and arm_caps is not None):
        return np.full(K, np.inf), why
    exclude = _contact_pairs(leg_caps, arm_caps, leg, meas)
    legs = world_capsules(leg_caps, leg, setup.base.T_nominal, q_leg_rad)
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


def pose_states(session: SessionArm, q_leg_rad, n_psi: int = 72):
    """The measurer's state at each pose on the session's branch: the elbow angle with most margin.

    Sweeps ``n_psi`` elbow angles; among those that keep limits and clearance, the one with
    the largest joint margin. Returns ``psi (k,)`` [rad], ``q_arm (k, 7)`` [rad] (NaN where
    no elbow angle works) and the reason (k,) of the best elbow angle where none works.
    """
    q = np.atleast_2d(np.asarray(q_leg_rad, dtype=float))
    k = q.shape[0]
    grid = np.linspace(-np.pi, np.pi, int(n_psi), endpoint=False)
    Q = np.repeat(q, grid.size, axis=0)
    psi = np.tile(grid, k)
    q_arm = session.solve(Q, psi)
    margin, _, reason = session.evaluate(Q, q_arm)
    score = np.where(reason == "ok", margin, -np.inf).reshape(k, grid.size)
    best = np.argmax(score, axis=1)
    pick = np.arange(k) * grid.size + best
    ok = np.isfinite(score[np.arange(k), best])
    # where nothing works, the reason of the angle with the largest margin
    fallback = np.arange(k) * grid.size + np.argmax(margin.reshape(k, grid.size), axis=1)
    why = np.where(ok, "ok", reason[fallback]).astype(str)
    q_out = np.where(ok[:, None], q_arm[pick], np.nan)
    return np.where(ok, psi[pick], np.nan), q_out, why


@dataclass(frozen=True)
class TransitionCheck:
    """Verdicts of T transitions.

    Attributes:
        ok: (T,) every waypoint feasible.
        reason: (T,) keys of :data:`TRANSITION_REASONS` ("ok", or why the first bad waypoint fails).
        fail_fraction: (T,) path parameter s in [0, 1] of the first bad waypoint (NaN if ok).
        min_margin_rad: (T,) least distance of the measurer's joints to its hard limits [rad].
        min_clearance_m: (T,) least body clearance along the path [m] (inf if unchecked).
        duration_s: (T,) least time the speed limits allow along the path [s] (inf if not ok).
        n_waypoints: (T,) waypoints (both ends included).
        n_points_checked: total waypoints evaluated, refinements included.
        bend_rad: (T,) the bend of the elbow-angle path kept (see :func:`check_transitions`).
    """

    ok: np.ndarray
    reason: np.ndarray
    fail_fraction: np.ndarray
    min_margin_rad: np.ndarray
    min_clearance_m: np.ndarray
    duration_s: np.ndarray
    n_waypoints: np.ndarray
    n_points_checked: int
    bend_rad: np.ndarray | None = None

    def words(self, t: int) -> str:
        """Why transition ``t`` fails, in words."""
        return TRANSITION_REASONS.get(str(self.reason[t]), str(self.reason[t]))


@dataclass(frozen=True)
class Waypoints:
    """One checked path (M waypoints).

    Attributes:
        s: (M,) path parameter in [0, 1].
        q_leg_rad: (M, n) limb joints [rad].
        q_arm_rad: (M, 7) measurer joints [rad], continuous.
        t_s: (M,) time from the path's start [s].
    """

    s: np.ndarray
    q_leg_rad: np.ndarray
    q_arm_rad: np.ndarray
    t_s: np.ndarray


def _grid(m: np.ndarray):
    """Flattened (transition index, s) of uniform grids with m[t] points each."""
    idx = np.repeat(np.arange(m.size), m)
    start = np.concatenate([[0], np.cumsum(m)[:-1]])
    k = np.arange(idx.size) - start[idx]
    return idx, k / (m[idx] - 1.0)


def _points(session: SessionArm, qa, qb, psi_a, dpsi, bend, m):
    idx, s = _grid(m)
    q_leg = qa[idx] + s[:, None] * (qb - qa)[idx]
    psi = psi_a[idx] + s * dpsi[idx] + bend[idx] * np.sin(np.pi * s)
    return idx, s, q_leg, session.solve(q_leg, psi)


def _steps(idx, q_leg, q_arm, T: int, speed):
    """Per transition: the largest joint step [rad] (inf where a waypoint has no solution) and the
    time [s] along its grid."""
    d = np.abs(np.diff(np.concatenate([q_leg, q_arm], axis=1), axis=0))
    same = idx[1:] == idx[:-1]
    d, at = d[same], idx[1:][same]
    d = np.where(np.isnan(d), np.inf, d)
    big = np.zeros(T)
    np.maximum.at(big, at, d.max(axis=1))
    dt = np.zeros(T)
    np.add.at(dt, at, (d / speed).max(axis=1))
    return big, dt


def _first_failure(idx, reason, T: int) -> np.ndarray:
    """Row (T,) of each transition's first failing waypoint, -1 where none fails."""
    first = np.full(T, -1)
    rows = np.flatnonzero(reason != "ok")
    if rows.size:
        t_bad, pos = np.unique(idx[rows], return_index=True)
        first[t_bad] = rows[pos]
    return first


def _check_paths(session: SessionArm, qa, qb, psi_a, dpsi, bend):
    """Check T paths (one elbow-angle bend each): coarse pass, then the refined grid of the survivors."""
    T = qa.shape[0]
    res = session.resolution_rad
    span = np.abs(qb - qa).max(axis=1)
    ok = np.ones(T, bool)
    reason = np.full(T, "ok", dtype=object)
    frac = np.full(T, np.nan)
    min_margin = np.full(T, np.inf)
    min_clear = np.full(T, np.inf)
    duration = np.full(T, np.inf)
    m_out = np.zeros(T, int)
    checked = 0
    # coarse pass: a failing waypoint fails the path, whatever the resolution
    m = np.maximum(np.ceil(span / (_COARSE * res)).astype(int) + 1, 3)
    idx, s, q_leg, q_arm = _points(session, qa, qb, psi_a, dpsi, bend, m)
    checked += idx.size
    _, _, why = session.evaluate(q_leg, q_arm)
    first = _first_failure(idx, why, T)
    fail = first >= 0
    ok[fail], reason[fail], frac[fail] = False, why[first[fail]], s[first[fail]]
    live = np.flatnonzero(~fail)
    # refine the survivors until no joint of either arm steps more than the resolution
    ends = q_arm[np.concatenate([[0], np.cumsum(m)[:-1]])], q_arm[np.cumsum(m) - 1]
    with np.errstate(invalid="ignore"):
        arm_span = np.nan_to_num(np.abs(ends[1] - ends[0]).max(axis=1))
    m = np.maximum(np.ceil(np.maximum(span, arm_span)[live] / res).astype(int) + 1, 2)
    cap = np.minimum(_MAX_GROWTH * m, _MAX_WAYPOINTS)  # beyond: a jump, not a fast continuous motion
    for _ in range(_MAX_REFINE + 1):
        if live.size == 0:
            break
        sub = (qa[live], qb[live], psi_a[live], dpsi[live], bend[live])
        idx, s, q_leg, q_arm = _points(session, *sub, m)
        checked += idx.size
        big, dt = _steps(idx, q_leg, q_arm, live.size, session.speed_rad_s)
        coarse = big > res * (1 + 1e-9)
        if not coarse.any():
            break
        with np.errstate(invalid="ignore", over="ignore"):
            grow = np.where(np.isfinite(big), np.ceil((m - 1) * big / res * 1.05), np.inf)
        stuck = coarse & (m >= cap)
        m = np.where(coarse, np.minimum(np.maximum(grow, m + 1), cap), m).astype(int)
        if not (coarse & ~stuck).any():
            break
    if live.size:
        margin, clearance, why = session.evaluate(q_leg, q_arm)
        # still too coarse: the solution jumps (it crosses a singularity where the branch changes)
        step = np.zeros(idx.size)
        same = idx[1:] == idx[:-1]
        with np.errstate(invalid="ignore"):
            step[1:] = np.where(same, np.abs(np.diff(np.concatenate([q_leg, q_arm], 1), axis=0)).max(1), 0)
        why = np.where((why == "ok") & (step > res * (1 + 1e-9)), "branch change", why)
        first = _first_failure(idx, why, live.size)
        bad = first >= 0
        ok[live[bad]] = False
        reason[live[bad]] = why[first[bad]]
        frac[live[bad]] = s[first[bad]]
        mm, cc = np.full(live.size, np.inf), np.full(live.size, np.inf)
        np.minimum.at(mm, idx, margin)
        np.minimum.at(cc, idx, clearance)
        min_margin[live], min_clear[live] = mm, cc
        duration[live] = np.where(bad, np.inf, dt)
        m_out[live] = m
    return TransitionCheck(ok, reason.astype(str), frac, min_margin, min_clear, duration, m_out, checked)


def check_transitions(session: SessionArm, qa_leg, qb_leg, psi_a, psi_b, keep: bool = False):
    """Check T transitions ``qa_leg[t] -> qb_leg[t]`` (T, n) [rad] with elbow angles psi_a -> psi_b (T,).

    The elbow angle follows ``psi_a + s wrap(psi_b - psi_a) + c sin(pi s)`` for each bend ``c`` of
    :data:`ELBOW_BENDS_RAD`, tried in that order (straight first) until one keeps every waypoint
    feasible (the bend is kept in :attr:`TransitionCheck.bend_rad`). An infeasible
    transition reports the straight elbow path's first failure. Returns a
    :class:`TransitionCheck` and, with ``keep``, the list of T :class:`Waypoints` (None for
    infeasible ones).
    """
    qa, qb = np.atleast_2d(np.asarray(qa_leg, float)), np.atleast_2d(np.asarray(qb_leg, float))
    psi_a = np.asarray(psi_a, float).reshape(-1)
    dpsi = _wrap(np.asarray(psi_b, float).reshape(-1) - psi_a)
    T = qa.shape[0]
    verdict = None
    bend = np.zeros(T)
    left = np.arange(T)
    checked = 0
    for c in ELBOW_BENDS_RAD:  # the straight elbow path first; bends only where it fails
        v = _check_paths(session, qa[left], qb[left], psi_a[left], dpsi[left], np.full(left.size, c))
        checked += v.n_points_checked
        if verdict is None:
            verdict = v
        else:
            win = v.ok
            for name in (
                "ok",
                "reason",
                "fail_fraction",
                "min_margin_rad",
                "min_clearance_m",
                "duration_s",
                "n_waypoints",
            ):
                getattr(verdict, name)[left[win]] = getattr(v, name)[win]
            bend[left[win]] = c
        left = left[~v.ok]
        if left.size == 0:
            break
    verdict = dataclasses.replace(verdict, n_points_checked=checked, bend_rad=bend)
    if not keep:
        return verdict
    paths = []
    for t in range(T):
        if not verdict.ok[t]:
            paths.append(None)
            continue
        m = verdict.n_waypoints[t : t + 1]
        one = (qa[t : t + 1], qb[t : t + 1], psi_a[t : t + 1], dpsi[t : t + 1], verdict.bend_rad[t : t + 1])
        _, s, q_leg, q_arm = _points(session, *one, m)
        dq = np.abs(np.diff(np.concatenate([q_leg, q_arm], axis=1), axis=0))
        t_s = np.concatenate([[0.0], np.cumsum((dq / session.speed_rad_s).max(axis=1))])
        paths.append(Waypoints(s, q_leg, q_arm, t_s))
    return verdict, paths


def transition_waypoints(session: SessionArm, qa_leg, qb_leg, psi_a: float, psi_b: float) -> Waypoints:
    """The waypoints of one feasible transition; SetupError naming the reason if it is not."""
    verdict, paths = check_transitions(session, qa_leg, qb_leg, [psi_a], [psi_b], keep=True)
    if not verdict.ok[0]:
        raise SetupError(
            f"the transition is infeasible: {verdict.words(0)} at s = {verdict.fail_fraction[0]:.2f}"
        )
    return paths[0]
