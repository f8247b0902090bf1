"""The limb's side of a check's move grids, computed once per move and waypoint count.

A move's waypoints on a uniform grid of m points (``s = k / (m - 1)``): the limb's
joints ``qa + s (qb - qa)``, the measurer's flange targets there and the targets'
psi-independent IK data (:func:`~optcal.planners.session.session_arm.prepare_targets`,
the session's elbow branch) depend on the move's ends and m only: not on the elbow
path's bend, the elbow band's shift or the rows checked with them. The bends a
move is tried with share its coarse grid and usually its first refined grid (the
ends of every bend's elbow path are the same), so :class:`LegGrids` keeps them per
(move, m) for the moves of one check; a row's numbers do not depend on the others,
so they are the numbers computed afresh. :class:`LegCapsules` does the same for the
limb's capsules at a grid's waypoints (the elbow band checks them three times).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from optcal.planners.reachability.spherical_arm_ik import PreparedPoses
from optcal.planners.session.session_arm import SessionArm, leg_capsules, prepare_targets

__all__ = ["GridStore", "LegCapsules", "LegGrids", "uniform_grid"]

Grid = tuple[np.ndarray, np.ndarray, PreparedPoses]
"""``(s (m,), q_leg (m, n), prepared)`` of one move's grid."""

MAX_KEPT_ROWS = 250_000
"""Waypoints a store keeps at most (about 0.5 kB each); beyond, grids are solved and not kept."""


class GridStore(dict[tuple[int, int], Grid]):
    """The grids kept, by (move key, m), and how many waypoints they hold. One store serves sessions of
    one setup, joint offset and elbow branch (``branch // 4``): the limb's side is theirs alike."""

    rows = 0


def uniform_grid(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flattened (transition index, s) of uniform grids with m[t] points each."""
    idx = np.repeat(np.arange(m.size), m)
    start = np.concatenate([[0], np.cumsum(m)[:-1]])
    k = np.arange(idx.size) - start[idx]
    return idx, k / (m[idx] - 1.0)


def _joined(parts: Sequence[PreparedPoses]) -> PreparedPoses:
    if len(parts) == 1:
        return parts[0]
    return PreparedPoses(
        np.concatenate([p.q4 for p in parts]),
        tuple(np.concatenate([p.f0[k] for p in parts]) for k in range(len(parts[0].f0))),
        tuple(np.concatenate([p.f3[k] for p in parts]) for k in range(len(parts[0].f3))),
        np.concatenate([p.R_G for p in parts]),
        np.concatenate([p.coef for p in parts]),
    )


class LegGrids:
    """The limb's side of T moves ``qa -> qb`` (T, n) on uniform grids, kept per (move, m).

    ``of(moves)``: the same store for a subset of the moves (its indices local to it);
    ``grid(m)``: ``(idx, s, q_leg, prepared)`` of every move of the view on m[t] points. ``store``
    and ``keys`` (T,): a store shared with other moves of the same setup (:class:`GridStore`) and the
    moves' keys in it (the same key: the same ends; default: their indices).
    """

    def __init__(self, session: SessionArm, qa: np.ndarray, qb: np.ndarray, moves: np.ndarray | None = None,
                 store: GridStore | None = None, keys: np.ndarray | None = None):
        self.session, self.qa, self.qb = session, qa, qb
        self.moves = np.arange(qa.shape[0]) if moves is None else np.asarray(moves, int)
        self._store = GridStore() if store is None else store
        self._keys = np.arange(qa.shape[0]) if keys is None else np.asarray(keys, int)

    def of(self, moves: np.ndarray) -> LegGrids:
        """The view of the moves ``moves`` (indices into this view), sharing the store."""
        return LegGrids(self.session, self.qa, self.qb, self.moves[np.asarray(moves, int)], self._store, self._keys)

    def grid(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, PreparedPoses]:
        """``(idx, s, q_leg, prepared)`` flattened over the view's moves on grids of m (len(moves),) points."""
        m = np.asarray(m, int)
        keys = [(int(t), int(c)) for t, c in zip(self._keys[self.moves], m, strict=True)]
        missing = [k for k, key in enumerate(keys) if key not in self._store]
        if len(missing) == len(keys):  # nothing kept: one batch, as computed afresh
            idx, s, q_leg, prep = self._solve(self.moves, m)
            if self._store.rows + idx.size <= MAX_KEPT_ROWS:
                self._keep(keys, _per_move(idx, s, q_leg, prep))
            return idx, s, q_leg, prep
        fresh: dict[tuple[int, int], Grid] = {}
        if missing:  # solved once; joined from here where the store is full
            at = np.array(missing)
            fresh = dict(zip([keys[k] for k in missing], _per_move(*self._solve(self.moves[at], m[at])), strict=True))
            self._keep(list(fresh), list(fresh.values()))
        grids = [self._store[key] if key in self._store else fresh[key] for key in keys]
        idx = np.repeat(np.arange(m.size), m)
        return (idx, np.concatenate([g[0] for g in grids]), np.concatenate([g[1] for g in grids]),
                _joined([g[2] for g in grids]))

    def _solve(self, moves: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, PreparedPoses]:
        session = self.session
        idx, s = uniform_grid(m)
        qa, qb = self.qa[moves], self.qb[moves]
        q_leg = qa[idx] + s[:, None] * (qb - qa)[idx]
        prep = prepare_targets(session.arm, session.flange_targets(q_leg), session.branch)
        return idx, s, q_leg, prep

    def _keep(self, keys: list[tuple[int, int]], grids: list[Grid]) -> None:
        """The moves' grids kept, all or none (none where the store would hold more than its cap)."""
        rows = sum(g[0].size for g in grids)
        if self._store.rows + rows > MAX_KEPT_ROWS:
            return
        self._store.rows += rows
        self._store.update(zip(keys, grids, strict=True))


def _per_move(idx: np.ndarray, s: np.ndarray, q_leg: np.ndarray, prep: PreparedPoses) -> list[Grid]:
    """A flattened grid of T moves (``idx`` sorted by move, every move with rows) as T ``(s, q_leg, prep)``."""
    stops = np.cumsum(np.bincount(idx))
    return [(s[a:b], q_leg[a:b], prep.rows(slice(a, b)))
            for a, b in zip(np.concatenate([[0], stops[:-1]]).tolist(), stops.tolist(), strict=True)]


class LegCapsules:
    """The limb's capsules at waypoints ``q_leg`` (N, n) [rad], computed on first use, row by row.

    ``at(rows)``: (len(rows), K, 2, 3) [m] (:func:`~optcal.planners.session.session_arm.leg_capsules`
    of those rows, the same numbers)."""

    def __init__(self, session: SessionArm, q_leg: np.ndarray):
        self.session, self.q_leg = session, q_leg
        self._caps: np.ndarray | None = None
        self._done = np.zeros(q_leg.shape[0], bool)

    def at(self, rows: np.ndarray) -> np.ndarray | None:
        """The capsules of rows ``rows`` (indices into ``q_leg``); None when the setup checks no clearance."""
        rows = np.asarray(rows, int)
        todo = np.unique(rows[~self._done[rows]])
        if todo.size or self._caps is None:
            caps = leg_capsules(self.session, self.q_leg[todo])
            if caps is None:
                return None
            if self._caps is None:
                self._caps = np.empty((self.q_leg.shape[0],) + caps.shape[1:])
            self._caps[todo] = caps
            self._done[todo] = True
        return self._caps[rows]
