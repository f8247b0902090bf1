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

With a band (``[session] elbow_band_deg``) the refined grid is also checked with
the elbow angle at both ends of the band, ``psi(s) ± band``: the measurer's
elbow is not commanded, and the move must stay feasible if it strays that far.

Many transitions are checked at once: every waypoint of every transition is
one row of a single batch. A transition's estimated time, what the order is
searched on, is the least time the speed limits allow along the path:
``sum_k max_j |dq_j,k| / (fraction v_j)`` over waypoint steps ``k`` and joints
``j`` of both arms; the session's moves then get their time laws
(:mod:`optcal.planners.session.timed_move`: accelerations limited, at rest at
both ends).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.planners.pool.shared_workspace import REASON_WORDS
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.session_arm import (
    CORNER,
    SessionArm,
    body_clearance,
    branch_solution,
    wrap_angle,
)

__all__ = [  # SessionArm, body_clearance, branch_solution, pose_states: where they were (now session_arm, elbow_states)
    "ELBOW_BENDS_RAD",
    "TRANSITION_REASONS",
    "Paths",
    "SessionArm",
    "TransitionCheck",
    "body_clearance",
    "branch_solution",
    "check_transitions",
    "elbow_change_rad",
    "elbow_path",
    "linked_any",
    "path_points",
    "pose_states",
]

TRANSITION_REASONS = {
    **{k: v for k, v in REASON_WORDS.items() if k != "singularity"},
    "out of reach": "the measurer cannot follow the foot on its branch (out of reach)",
    "leg joint limits": "the leg would pass its joint limits",
    "branch change": ("the measurer would have to jump between IK branches (the path crosses a singularity)"),
    "elbow band": "the measurer's elbow has no room to stray from the planned angle here",
    "branch margin": "the measurer would come within [plan] branch_margin_deg of a branch change (a2, a4 or a6 near 0)",
}
TRANSITION_REASONS.update(
    {f"{k}{CORNER}": f"{v} on a robot the setup's prior allows (a prior corner, [plan] robust_k)"
     for k, v in list(TRANSITION_REASONS.items()) if k != "ok"}
)
"""Words of :attr:`TransitionCheck.reason`."""

_MAX_REFINE = 4  # grid refinements before a jump is called a branch change
_MAX_WAYPOINTS = 5000  # per transition: beyond, the measurer's joints race near a singularity
_MAX_GROWTH = 8  # a grid refined past this many times its first estimate is a jump
_COARSE = 5.0  # the coarse pass steps this many resolutions in the limb's joints
_BAND_JUMP = 3.0  # a band path stepping more than this many resolutions jumps branch
ELBOW_BENDS_RAD = np.deg2rad([0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0])
"""Bends c [rad] of the elbow-angle paths tried per transition (0 = straight)."""


@dataclass(frozen=True)
class TransitionCheck:
    """Verdicts of T transitions.

    Attributes:
        ok: (T,) every waypoint feasible (over the elbow band when one is checked).
        reason: (T,) keys of :data:`TRANSITION_REASONS` ("ok", or why the first bad waypoint fails).
        fail_fraction: (T,) path parameter s in [0, 1] of the first bad waypoint (NaN if ok).
        min_margin_rad: (T,) least distance of the measurer's joints to its hard limits [rad].
        min_clearance_m: (T,) least body clearance along the path [m] (inf if unchecked).
        duration_s: (T,) the estimated time of the move [s] (inf if not ok): the speed-only time,
            what the order is searched on (the session's moves then get their time laws).
        n_waypoints: (T,) waypoints (both ends included).
        n_points_checked: total waypoints evaluated, refinements included.
        bend_rad: (T,) the bend of the elbow-angle path kept (see :func:`check_transitions`).
        speed_only_s: (T,) the least time under the speed limits alone [s] (inf if not ok).
        in_band: (T,) where a transition fails, whether it fails only with the elbow off the plan.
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
    speed_only_s: np.ndarray | None = None
    in_band: np.ndarray | None = None

    def words(self, t: int) -> str:
        """Why transition ``t`` fails, in words."""
        text = TRANSITION_REASONS.get(str(self.reason[t]), str(self.reason[t]))
        if self.in_band is not None and self.in_band[t]:
            text += " with the elbow at the edge of its band"
        return text


_FIELDS = ("ok", "reason", "fail_fraction", "min_margin_rad", "min_clearance_m", "duration_s", "n_waypoints",
           "speed_only_s", "in_band")


def _grid(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flattened (transition index, s) of uniform grids with m[t] points each."""
    idx = np.repeat(np.arange(m.size), m)
    start = np.concatenate([[0], np.cumsum(m)[:-1]])
    k = np.arange(idx.size) - start[idx]
    return idx, k / (m[idx] - 1.0)


def elbow_path(psi_a: npt.ArrayLike, dpsi: npt.ArrayLike, bend: npt.ArrayLike, s: npt.ArrayLike) -> np.ndarray:
    """The planned elbow angle [rad] at path parameters s: ``psi_a + s dpsi + bend sin(pi s)``."""
    s = np.asarray(s, dtype=float)
    return np.asarray(psi_a) + s * np.asarray(dpsi) + np.asarray(bend) * np.sin(np.pi * s)


Paths = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""``(qa (T, n), qb (T, n), psi_a (T,), dpsi (T,), bend (T,))``: T moves' ends, elbow angles and bends."""


def path_points(
    session: SessionArm,
    qa: np.ndarray,
    qb: np.ndarray,
    psi_a: np.ndarray,
    dpsi: np.ndarray,
    bend: np.ndarray,
    m: np.ndarray,
    shift: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """T paths on uniform grids of m (T,) points: ``(transition index, s, q_leg, q_arm)``, flattened;
    the elbow at :func:`elbow_path` plus ``shift`` [rad]."""
    idx, s = _grid(m)
    q_leg = qa[idx] + s[:, None] * (qb - qa)[idx]
    return idx, s, q_leg, session.solve(q_leg, elbow_path(psi_a[idx], dpsi[idx], bend[idx], s) + shift)


def _steps(
    idx: np.ndarray, q_leg: np.ndarray, q_arm: np.ndarray, T: int, session: SessionArm
) -> tuple[np.ndarray, np.ndarray]:
    """Per transition: the largest joint step [rad] (inf where a waypoint has no solution) and the
    speed-only time [s] along its grid (the order's estimate)."""
    d = np.abs(np.diff(np.concatenate([q_leg, q_arm], axis=1), axis=0))
    same = idx[1:] == idx[:-1]
    d, at = np.where(np.isnan(d[same]), np.inf, d[same]), idx[1:][same]
    big = np.zeros(T)
    np.maximum.at(big, at, d.max(axis=1))
    dt = np.zeros(T)
    np.add.at(dt, at, (d / session.speed_rad_s).max(axis=1))
    return big, dt


def _first_failure(idx: np.ndarray, reason: np.ndarray, T: int) -> np.ndarray:
    """Row (T,) of each transition's first failing waypoint, -1 where none fails."""
    first = np.full(T, -1)
    rows = np.flatnonzero(reason != "ok")
    if rows.size:
        t_bad, pos = np.unique(idx[rows], return_index=True)
        first[t_bad] = rows[pos]
    return first


def _jumps(idx: np.ndarray, q_leg: np.ndarray, q_arm: np.ndarray, limit: float) -> np.ndarray:
    """(N,) waypoints whose largest joint step from the previous one (same transition) exceeds ``limit``."""
    step = np.zeros(idx.size)
    same = idx[1:] == idx[:-1]
    with np.errstate(invalid="ignore"):
        step[1:] = np.where(same, np.abs(np.diff(np.concatenate([q_leg, q_arm], 1), axis=0)).max(1), 0)
    return step > limit


def _band_verdict(
    session: SessionArm, sub: Paths, m: np.ndarray, idx: np.ndarray, q_leg: np.ndarray, why: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The refined grid re-checked with the elbow at both ends of the band: ``(why, in_band, margin,
    clearance)`` per waypoint, the band's failures where the plan's own angle passes."""
    in_band = np.zeros(idx.size, bool)
    margins, clears = [], []
    qa, qb, psi_a, dpsi, bend = sub
    session = dataclasses.replace(session, corners=())  # the prior corners hold at the planned elbow angle
    for shift in (-session.band_rad, session.band_rad):
        _, _, _, q_arm = path_points(session, qa, qb, psi_a, dpsi, bend, m, shift=shift)
        margin, clearance, why_b = session.evaluate(q_leg, q_arm)
        jump = _jumps(idx, q_leg, q_arm, _BAND_JUMP * session.resolution_rad)
        why_b = np.where((why_b == "ok") & jump, "branch change", why_b)
        new = (why == "ok") & (why_b != "ok")
        why, in_band = np.where(new, why_b, why), in_band | new
        margins.append(margin)
        clears.append(clearance)
    return why, in_band, np.minimum(*margins), np.minimum(*clears)


def _check_paths(
    session: SessionArm, qa: np.ndarray, qb: np.ndarray, psi_a: np.ndarray, dpsi: np.ndarray, bend: np.ndarray
) -> TransitionCheck:
    """Check T paths (one elbow-angle bend each): coarse pass, then the refined grid of the survivors."""
    T = qa.shape[0]
    res = session.resolution_rad
    span = np.abs(qb - qa).max(axis=1)
    out = {
        "ok": np.ones(T, bool),
        "reason": np.full(T, "ok", dtype=object),
        "fail_fraction": np.full(T, np.nan),
        "min_margin_rad": np.full(T, np.inf),
        "min_clearance_m": np.full(T, np.inf),
        "duration_s": np.full(T, np.inf),
        "n_waypoints": np.zeros(T, int),
        "speed_only_s": np.full(T, np.inf),
        "in_band": np.zeros(T, bool),
    }
    checked = 0
    if T == 0:  # no moves: an empty verdict (the grids below need a first waypoint)
        out["reason"] = out["reason"].astype(str)
        return TransitionCheck(n_points_checked=0, **out)
    # coarse pass: a failing waypoint fails the path, whatever the resolution
    m = np.maximum(np.ceil(span / (_COARSE * res)).astype(int) + 1, 3)
    idx, s, q_leg, q_arm = path_points(session, qa, qb, psi_a, dpsi, bend, m)
    checked += idx.size
    _, _, why = session.evaluate(q_leg, q_arm)
    first = _first_failure(idx, why, T)
    fail = first >= 0
    out["ok"][fail], out["reason"][fail], out["fail_fraction"][fail] = False, why[first[fail]], s[first[fail]]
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
        sub: Paths = (qa[live], qb[live], psi_a[live], dpsi[live], bend[live])
        idx, s, q_leg, q_arm = path_points(session, *sub, m=m)
        checked += idx.size
        big, dt = _steps(idx, q_leg, q_arm, live.size, session)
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
        why = np.where((why == "ok") & _jumps(idx, q_leg, q_arm, res * (1 + 1e-9)), "branch change", why)
        in_band = np.zeros(idx.size, bool)
        if session.band_rad > 0:
            why, in_band, m_b, c_b = _band_verdict(session, sub, m, idx, q_leg, why)
            margin, clearance = np.minimum(margin, m_b), np.minimum(clearance, c_b)
            checked += 2 * idx.size
        first = _first_failure(idx, why, live.size)
        bad = first >= 0
        out["ok"][live[bad]] = False
        out["reason"][live[bad]] = why[first[bad]]
        out["fail_fraction"][live[bad]] = s[first[bad]]
        out["in_band"][live[bad]] = in_band[first[bad]]
        mm, cc = np.full(live.size, np.inf), np.full(live.size, np.inf)
        np.minimum.at(mm, idx, margin)
        np.minimum.at(cc, idx, clearance)
        out["min_margin_rad"][live], out["min_clearance_m"][live] = mm, cc
        out["duration_s"][live] = out["speed_only_s"][live] = np.where(bad, np.inf, dt)
        out["n_waypoints"][live] = m
    out["reason"] = out["reason"].astype(str)
    return TransitionCheck(n_points_checked=checked, **out)


def _moves(
    qa_leg: npt.ArrayLike, qb_leg: npt.ArrayLike, psi_a: npt.ArrayLike, psi_b: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """T moves as arrays: ``(qa (T, n), qb (T, n), psi_a (T,), the elbow change wrap(psi_b - psi_a) (T,))``."""
    qa, qb = np.atleast_2d(np.asarray(qa_leg, float)), np.atleast_2d(np.asarray(qb_leg, float))
    psi_from = np.asarray(psi_a, float).reshape(-1)
    return qa, qb, psi_from, elbow_change_rad(psi_from, np.asarray(psi_b, float).reshape(-1))


def check_transitions(
    session: SessionArm, qa_leg: npt.ArrayLike, qb_leg: npt.ArrayLike, psi_a: npt.ArrayLike, psi_b: npt.ArrayLike
) -> TransitionCheck:
    """Check T transitions ``qa_leg[t] -> qb_leg[t]`` (T, n) [rad] with elbow angles psi_a -> psi_b (T,).

    The elbow angle follows ``psi_a + s wrap(psi_b - psi_a) + c sin(pi s)`` (:func:`elbow_path`)
    for each bend ``c`` of :data:`ELBOW_BENDS_RAD`, tried in that order (straight first) until
    one keeps every waypoint feasible (the bend is kept in :attr:`TransitionCheck.bend_rad`),
    over the session's elbow band. An infeasible transition reports the straight elbow path's
    first failure. The timed waypoints of feasible ones:
    :func:`optcal.planners.session.timed_move.timed_moves`.
    """
    qa, qb, psi_from, dpsi = _moves(qa_leg, qb_leg, psi_a, psi_b)
    T = qa.shape[0]
    verdict: TransitionCheck | None = None
    bend = np.zeros(T)
    left = np.arange(T)
    checked = 0
    for c in ELBOW_BENDS_RAD:  # the straight elbow path first; bends only where it fails
        v = _check_paths(session, qa[left], qb[left], psi_from[left], dpsi[left], np.full(left.size, c))
        checked += v.n_points_checked
        if verdict is None:
            verdict = v
        else:
            win = v.ok
            for name in _FIELDS:
                getattr(verdict, name)[left[win]] = getattr(v, name)[win]
            bend[left[win]] = c
        left = left[~v.ok]
        if left.size == 0:
            break
    if verdict is None:  # no bends to try: a bug of ELBOW_BENDS_RAD
        raise ArgumentError("ELBOW_BENDS_RAD", "must hold at least the straight elbow path (0)")
    return dataclasses.replace(verdict, n_points_checked=checked, bend_rad=bend)


def linked_any(
    session: SessionArm,
    qa_leg: np.ndarray,
    qb_leg: np.ndarray,
    psi_a: np.ndarray,
    psi_b: np.ndarray,
    group: np.ndarray,
    n_groups: int,
) -> tuple[np.ndarray, int]:
    """``(linked (n_groups,), checked)``: per group of transitions (``group`` (T,) in 0..n_groups-1),
    whether :func:`check_transitions` finds any of them feasible, and the waypoints evaluated.

    The same answer for less work: each bend of :data:`ELBOW_BENDS_RAD` is tried only on the
    transitions of groups no transition has linked yet (a group with a straight move needs no
    bend on its others).
    """
    qa, qb, psi_from, dpsi = _moves(qa_leg, qb_leg, psi_a, psi_b)
    group = np.asarray(group, int).reshape(-1)
    linked = np.zeros(n_groups, bool)
    left = np.arange(qa.shape[0])
    checked = 0
    for c in ELBOW_BENDS_RAD:
        left = left[~linked[group[left]]]
        if left.size == 0:
            break
        v = _check_paths(session, qa[left], qb[left], psi_from[left], dpsi[left], np.full(left.size, c))
        checked += v.n_points_checked
        linked[group[left[v.ok]]] = True
        left = left[~v.ok]
    return linked, checked


def elbow_change_rad(psi_a: npt.ArrayLike, psi_b: npt.ArrayLike) -> np.ndarray:
    """The planned elbow path's change ``wrap(psi_b - psi_a)`` [rad] (the straight part of :func:`elbow_path`)."""
    return wrap_angle(np.asarray(psi_b, float) - np.asarray(psi_a, float))
