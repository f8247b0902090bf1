"""The elbow-angle paths of a move, its coarse grid, and the bends that cannot pass it.

A move's elbow angle follows ``psi_a + s dpsi + c sin(pi s)`` (:func:`elbow_path`)
for a bend ``c``; the transition check (:mod:`.transition_check`) first steps the
path on a coarse grid (:func:`coarse_counts`: a failing waypoint there fails the
move whatever the resolution), straight first and the bends only where the
straight path fails. :class:`BendRefusal` answers, before a bend's full check,
whether its coarse pass must fail for a clearance-free reason (out of reach, the
measurer's limits, the branch margin, the leg's limits): the limb's waypoints,
their flange targets and the targets' psi-independent IK data are the same for
every bend, so they are computed once and each bend costs only its angles. It
refuses exactly the moves that bend's coarse pass would fail on those reasons
(the same numbers, row by row): a refused bend is one the full check would
not have kept.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.planners.session.leg_grids import LegGrids
from optcal.planners.session.session_arm import SessionArm, branch_solution

__all__ = ["COARSE_STEPS", "BendRefusal", "coarse_counts", "elbow_path"]

COARSE_STEPS = 5.0
"""The coarse pass steps this many resolutions in the limb's joints."""


def coarse_counts(span: np.ndarray, resolution_rad: float) -> np.ndarray:
    """Waypoints (T,) of the coarse pass of moves whose largest limb joint change is ``span`` (T,) [rad]."""
    return np.maximum(np.ceil(span / (COARSE_STEPS * resolution_rad)).astype(int) + 1, 3)


def elbow_path(psi_a: npt.ArrayLike, dpsi: npt.ArrayLike, bend: npt.ArrayLike, s: npt.ArrayLike) -> np.ndarray:
    """The planned elbow angle [rad] at path parameters s: ``psi_a + s dpsi + bend sin(pi s)``."""
    s = np.asarray(s, dtype=float)
    return np.asarray(psi_a) + s * np.asarray(dpsi) + np.asarray(bend) * np.sin(np.pi * s)


class BendRefusal:
    """The coarse grids of T moves, their limb waypoints and flange targets prepared once for every bend.

    ``refused(moves, bend)``: (len(moves),) where that bend's coarse pass fails on a clearance-free
    reason of :meth:`SessionArm.limit_reasons` (so the move's check with that bend fails).
    """

    def __init__(self, session: SessionArm, qa: np.ndarray, qb: np.ndarray, psi_a: np.ndarray, dpsi: np.ndarray,
                 grids: LegGrids | None = None):
        self.session, self.psi_a, self.dpsi = session, psi_a, dpsi
        m = coarse_counts(np.abs(qb - qa).max(axis=1), session.resolution_rad)
        grids = LegGrids(session, qa, qb) if grids is None else grids  # the limb's side, where kept
        self.idx, self.s, self.q_leg, self.prep = grids.grid(m)
        self.n_points = self.idx.size

    def refused(self, moves: np.ndarray, bend: float) -> np.ndarray:
        """(len(moves),) the moves (indices 0..T-1, ascending) whose coarse pass with ``bend`` must fail."""
        moves = np.asarray(moves, int)
        rows = np.flatnonzero(np.isin(self.idx, moves))
        if rows.size == 0:
            return np.zeros(moves.size, bool)
        idx, s = self.idx[rows], self.s[rows]
        psi = elbow_path(self.psi_a[idx], self.dpsi[idx], bend, s) + 0.0  # as _at_elbow adds its shift (-0.0 -> 0.0)
        arm = self.session
        q_arm = branch_solution(arm.arm, None, arm.branch, psi, self.prep.rows(rows))
        _, reason = arm.limit_reasons(self.q_leg[rows], q_arm)
        bad = np.zeros(self.psi_a.size, bool)
        bad[idx[reason != "ok"]] = True
        return bad[moves]
