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

One elbow-angle path is checked by :func:`~optcal.planners.session.path_check.check_paths`;
:func:`bend_trials` tries the bends in order on the moves the earlier ones fail,
but for those whose coarse pass with a bend must fail
(:class:`~optcal.planners.session.bend_paths.BendRefusal`): the same verdicts.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Iterator, Sequence

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.planners.session.bend_paths import BendRefusal, elbow_path
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.leg_grids import LegGrids
from optcal.planners.session.path_check import (
    TRANSITION_REASONS,
    VERDICT_FIELDS,
    Paths,
    TransitionCheck,
    check_paths,
    path_points,
)
from optcal.planners.session.session_arm import (
    SessionArm,
    body_clearance,
    branch_solution,
    wrap_angle,
)

__all__ = [  # SessionArm, body_clearance, branch_solution, elbow_path, pose_states: where they were
    "ELBOW_BENDS_RAD",
    "TRANSITION_REASONS",
    "Paths",
    "SessionArm",
    "TransitionCheck",
    "bend_trials",
    "body_clearance",
    "branch_solution",
    "check_paths",
    "check_transitions",
    "elbow_change_rad",
    "elbow_path",
    "linked_any",
    "path_points",
    "pose_states",
]

ELBOW_BENDS_RAD = np.deg2rad([0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0])
"""Bends c [rad] of the elbow-angle paths tried per transition (0 = straight)."""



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
    verdict: TransitionCheck | None = None
    bend = np.zeros(qa.shape[0])
    checked = 0
    for c, tried, v, extra in bend_trials(session, qa, qb, psi_from, dpsi):  # straight first, bends where it fails
        checked += v.n_points_checked + extra
        if verdict is None:
            verdict = v
        else:
            win = v.ok
            for name in VERDICT_FIELDS:
                getattr(verdict, name)[tried[win]] = getattr(v, name)[win]
            bend[tried[win]] = c
    if verdict is None:  # no bends to try: a bug of ELBOW_BENDS_RAD
        raise ArgumentError("ELBOW_BENDS_RAD", "must hold at least the straight elbow path (0)")
    return dataclasses.replace(verdict, n_points_checked=checked, bend_rad=bend)


def bend_trials(
    session: SessionArm,
    qa: np.ndarray,
    qb: np.ndarray,
    psi_from: np.ndarray,
    dpsi: np.ndarray,
    needed: Callable[[np.ndarray], np.ndarray] | None = None,
    first: Sequence[np.ndarray] = (),
    only_ok: bool = False,
    grids: LegGrids | None = None,
) -> Iterator[tuple[float, np.ndarray, TransitionCheck, int]]:
    """``(bend, moves, verdict, extra points)`` per bend of :data:`ELBOW_BENDS_RAD` in order: the bend
    checked (:func:`check_paths`) on the moves no earlier bend kept (and, given ``needed(moves) -> mask``,
    asked before each bend, still needed), but for those whose coarse pass with it must fail
    (:class:`~optcal.planners.session.bend_paths.BendRefusal`, built once for the bent retries: its
    waypoints are the extra points). The same verdicts as checking every bend on every move left.
    ``first``: moves whose straight path is checked before the others' (``needed`` asked again after);
    ``only_ok``: only feasibility asked for, the straight pass's failures too (:func:`check_paths`; the
    bends' failures are never kept); ``grids``: the limb's side of the T moves' grids where kept with
    other moves' (:class:`~optcal.planners.session.leg_grids.LegGrids`; by default kept for these)."""
    T = qa.shape[0]
    left = np.arange(T)
    grids = LegGrids(session, qa, qb) if grids is None else grids  # the limb's side, shared by the bends
    refusal: BendRefusal | None = None
    at = np.full(T, -1)
    straight = np.zeros(T, bool)  # checked straight already (``first``)
    for chunk in first:
        tried = np.intersect1d(left, chunk)
        tried = tried[needed(tried)] if needed is not None else tried
        c0 = ELBOW_BENDS_RAD[0]
        v = check_paths(session, qa[tried], qb[tried], psi_from[tried], dpsi[tried], np.full(tried.size, c0), only_ok,
                        grids.of(tried))
        yield float(c0), tried, v, 0
        straight[tried] = True
        left = left[~np.isin(left, tried[v.ok])]
    for k, c in enumerate(ELBOW_BENDS_RAD):
        if needed is not None:
            left = left[needed(left)]
        if k > 0 and left.size == 0:
            return
        tried, extra = left[~straight[left]], 0
        if k > 0:
            if refusal is None:
                refusal = BendRefusal(session, qa[left], qb[left], psi_from[left], dpsi[left], grids.of(left))
                at[left], extra = np.arange(left.size), refusal.n_points
            tried = left[~refusal.refused(at[left], float(c))]
        v = check_paths(session, qa[tried], qb[tried], psi_from[tried], dpsi[tried], np.full(tried.size, c),
                        only_ok or k > 0, grids.of(tried))
        yield float(c), tried, v, extra
        left = left[~np.isin(left, tried[v.ok])]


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

    The same answer for less work: the straight paths are checked each group's shortest moves
    first (:data:`_LINK_RANKS`), and each later batch and each bend of :data:`ELBOW_BENDS_RAD`
    only on the transitions of groups no transition has linked yet (a group with one feasible
    move needs no check of its others).
    """
    qa, qb, psi_from, dpsi = _moves(qa_leg, qb_leg, psi_a, psi_b)
    group = np.asarray(group, int).reshape(-1)
    linked = np.zeros(n_groups, bool)
    checked = 0
    needed = lambda left: ~linked[group[left]]  # noqa: E731
    first = _shortest_first(np.abs(qb - qa).max(axis=1) if qa.size else np.zeros(0), group)
    for _, tried, v, extra in bend_trials(session, qa, qb, psi_from, dpsi, needed, first, only_ok=True):
        checked += v.n_points_checked + extra
        linked[group[tried[v.ok]]] = True
    return linked, checked


_LINK_RANKS = (0, 2, 6)
"""The straight batches of :func:`linked_any`: each group's moves of these ranks by length on (the
shortest 2, the next 4, the rest)."""


def _shortest_first(length: np.ndarray, group: np.ndarray) -> list[np.ndarray]:
    """Transitions (indices) in batches by their rank of ``length`` within their group (:data:`_LINK_RANKS`)."""
    order = np.lexsort((length, group))  # by group, the shortest first
    g = group[order]
    new_group = np.concatenate([[True], g[1:] != g[:-1]]) if g.size else np.zeros(0, bool)
    starts = np.flatnonzero(new_group)
    rank = np.arange(g.size) - starts[np.cumsum(new_group) - 1]
    edges = [*_LINK_RANKS, np.inf]
    return [np.sort(order[(rank >= a) & (rank < b)]) for a, b in itertools.pairwise(edges)]


def elbow_change_rad(psi_a: npt.ArrayLike, psi_b: npt.ArrayLike) -> np.ndarray:
    """The planned elbow path's change ``wrap(psi_b - psi_a)`` [rad] (the straight part of :func:`elbow_path`)."""
    return wrap_angle(np.asarray(psi_b, float) - np.asarray(psi_a, float))
