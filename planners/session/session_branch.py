"""The measurer's branch for a session: one IK branch serves every move, chosen for the poses to link.

The measurer cannot change branch on the way (shoulder, elbow and wrist signs),
so one branch serves the whole session. When none is given (a resumed session
keeps the branch it was bolted on: :func:`optcal.planners.session.session_arm.branch_of`
of its measured a1..a7), the chosen one keeps every required node feasible
(home), then links the most nodes by feasible moves (the largest connected
group, checked at a coarse 5° resolution without the elbow band: a cheap proxy;
or, given a fixed order, the most of its moves feasible), then has the most
feasible nodes and the most joint margin; the first such branch wins a tie.
The branches are checked most feasible nodes first, and one whose feasible
nodes (what it could link at most) cannot beat the best so far is not checked
(:func:`~optcal.planners.session.move_graph.linked_groups` finds the groups):
the same choice for less work.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Iterable

import numpy as np

import optcal.forked_calls as forked_calls
from optcal.errors import ArgumentError
from optcal.files.setup_file import Setup
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.leg_grids import GridStore
from optcal.planners.session.move_graph import linked_groups
from optcal.planners.session.session_arm import SessionArm, session_arm
from optcal.planners.session.session_settings import SessionSettings
from optcal.planners.session.transition_check import check_transitions

__all__ = ["choose_branch"]

_BRANCH_RESOLUTION_RAD = np.deg2rad(5.0)  # the coarse check that ranks the branches


Key = tuple[bool, int, int, float]
"""A branch's ranking key (larger is better): (required nodes feasible, nodes linked, feasible nodes, margin)."""


def _bound(arm: SessionArm, q_arm: np.ndarray, ok: np.ndarray, must: np.ndarray, n_moves: int | None) -> tuple[Key, bool]:
    """``(key, exact)``: the branch's key without its move check, the nodes linked bounded by the nodes
    feasible (or the moves of a fixed order); ``exact`` where no move check is needed."""
    measurer = arm.setup.planning_measurer()
    lo, hi = measurer.lower_rad, measurer.upper_rad
    if not ok[must].all() or ok.sum() < 2:
        return (False, 0, int(ok.sum()), 0.0), True
    rows = np.flatnonzero(ok)
    margin = float(np.sum(np.min(np.minimum(q_arm[rows] - lo, hi - q_arm[rows]), axis=1)))
    return (True, int(ok.sum()) if n_moves is None else n_moves, int(ok.sum()), margin), False


def _linked(
    arm: SessionArm, q_nodes: np.ndarray, psi: np.ndarray, ok: np.ndarray, must: np.ndarray,
    moves: tuple[np.ndarray, np.ndarray] | None, stores: dict[int, GridStore],
) -> int:
    """The nodes the feasible moves link (the largest group, or home's), or the fixed order's feasible moves;
    ``stores``: the limb's side of the moves' grids kept for the other branches, per elbow branch."""
    if moves is not None:
        a, c = moves
        v = check_transitions(dataclasses.replace(arm, band_rad=0.0), q_nodes[a], q_nodes[c], psi[a], psi[c])
        return int(v.ok.sum())
    rows = np.flatnonzero(ok)
    coarse = dataclasses.replace(  # a cheap proxy: the nominal model only
        arm, resolution_rad=_BRANCH_RESOLUTION_RAD, band_rad=0.0, acceleration_rad_s2=None, corners=()
    )
    store = stores.setdefault(arm.branch // 4, GridStore())  # the limb's side: the same on every branch of an elbow
    label = linked_groups(coarse, q_nodes[rows], psi[rows], store, rows)
    if must.size:
        return int(np.sum(label == label[np.flatnonzero(rows == must[0])[0]]))
    return int(np.bincount(np.unique(label, return_inverse=True)[1]).max())


def choose_branch(
    setup: Setup,
    settings: SessionSettings,
    q_nodes: np.ndarray,
    must: np.ndarray,
    moves: tuple[np.ndarray, np.ndarray] | None = None,
    branches: Iterable[int] = range(8),
    offset_rad: np.ndarray | None = None,
) -> tuple[SessionArm, np.ndarray, np.ndarray, np.ndarray]:
    """``(arm, psi, q_arm, why)``: the branch's :class:`SessionArm` and its states at the nodes (N,).

    ``must``: nodes that must be feasible (home); ``moves``: (from, to) node arrays of a fixed
    order, or None (the order is free); ``branches``: those to consider (one for a resumed
    session); ``offset_rad``: the limb's joint offsets of the model (the calibration's estimate).
    """
    branches = list(branches)
    if len(branches) == 1:  # a resumed session keeps its branch: nothing to rank
        arm = session_arm(setup, settings, branches[0], offset_rad)
        return (arm, *pose_states(arm, q_nodes))
    arms = [session_arm(setup, settings, b, offset_rad) for b in branches]
    states = [(arm, *s) for arm, s in zip(arms, _states(arms, q_nodes), strict=True)]
    n_moves = None if moves is None else int(np.size(moves[0]))
    bounds = [_bound(arm, q_arm, why == "ok", must, n_moves) for arm, _, q_arm, why in states]
    stores: dict[int, GridStore] = {}

    def key_of(k: int) -> Key:
        arm, psi, _, why = states[k]
        key, exact = bounds[k]
        return key if exact else (key[0], _linked(arm, q_nodes, psi, why == "ok", must, moves, stores), key[2], key[3])

    best = _ranked(bounds, key_of)
    if best is None:
        raise ArgumentError("branches", "must name at least one branch (0..7)")
    return states[best]


def _states(arms: list[SessionArm], q_nodes: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """:func:`pose_states` of the nodes on each branch, the branches shared between the cores."""
    parts = [list(range(k, len(arms), 2)) for k in range(min(2, len(arms)))]
    if not forked_calls.will_fork() or len(parts) < 2:
        return [pose_states(arm, q_nodes) for arm in arms]
    done = forked_calls.call_all([lambda p=p: [pose_states(arms[k], q_nodes) for k in p] for p in parts])
    found = {k: s for p, states in zip(parts, done, strict=True) for k, s in zip(p, states, strict=True)}
    return [found[k] for k in range(len(arms))]


def _ranked(bounds: list[tuple[Key, bool]], key_of: Callable[[int], Key]) -> int | None:
    """The branch of the largest ``(key, -k)``, ``key_of(k)`` found for each but those whose bound cannot
    beat the best found so far, largest bound first: on every core (:mod:`optcal.forked_calls`), the best
    so far shared (:class:`_Best`); on one core, one after the other. The same branch either way: the
    branch of the largest key is never skipped (its bound is at least its key, the best so far at most it)."""
    best = _Best()

    def ranked(k: int) -> tuple[Key, int] | None:
        if best.beats((bounds[k][0], -k)):
            return None
        found = (key_of(k), -k)
        best.offer(found)
        return found

    order = sorted(range(len(bounds)), key=lambda k: (bounds[k][0], -k), reverse=True)
    found = [f for f in forked_calls.call_all([functools.partial(ranked, k) for k in order]) if f is not None]
    return -max(found)[1] if found else None


class _Best:
    """The largest ``(key, -k)`` found so far, in shared memory (forked workers see it) as floats
    (exact: flags, counts and margins compare the same)."""

    def __init__(self) -> None:
        import multiprocessing  # here: a plan's other modules import none of it unless they fork (~10 ms)

        # the context the workers fork with (the default where nothing forks: no fork on some systems)
        self._value = multiprocessing.get_context("fork" if forked_calls.will_fork() else None).Array("d", 5)
        self._value[0] = -np.inf  # none yet

    def _floats_now(self) -> tuple[float, ...]:
        return tuple(float(self._value[i]) for i in range(5))

    def beats(self, bound: tuple[Key, int]) -> bool:
        """Whether the best so far beats ``bound`` (a branch whose bound it beats cannot win)."""
        with self._value.get_lock():
            return self._value[0] > -np.inf and _floats(bound) < self._floats_now()

    def offer(self, found: tuple[Key, int]) -> None:
        with self._value.get_lock():
            if self._value[0] == -np.inf or _floats(found) > self._floats_now():
                self._value[:] = list(_floats(found))


def _floats(found: tuple[Key, int]) -> tuple[float, ...]:
    (ok, linked, feasible, margin), minus_k = found
    return float(ok), float(linked), float(feasible), float(margin), float(minus_k)
