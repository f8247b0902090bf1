"""The measurer's elbow at the poses of a session: the angles that keep limits and clearance, with room.

At a pose the measurer's flange is fixed, its elbow angle psi is free. On the
session's branch, :func:`elbow_table` sweeps a grid of psi at each pose; an
angle is usable when it and every grid angle within the elbow band
(``[session] elbow_band_deg``: the uncommanded elbow may stray that far) keep
the limits and the clearance. :func:`pose_states` takes the usable angle with
the most joint margin over its band; :func:`states_at` any other (the
chainer's alternative elbow states).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.planners.session.leg_grids import LegCapsules
from optcal.planners.session.session_arm import SessionArm, branch_solution, prepare_targets

__all__ = ["ElbowTable", "elbow_table", "pose_states", "states_at"]


@dataclass(frozen=True)
class ElbowTable:
    """The measurer's elbow angles at k poses on the session's branch, swept over a grid of P angles.

    Attributes:
        psi_rad: (P,) the grid [rad], evenly spaced over a turn.
        ok: (k, P) the angle keeps limits and clearance, and so does every grid angle within the band.
        margin_rad: (k, P) least joint margin over the band [rad] (-inf where not ok).
        reason: (k, P) why the angle itself fails ("ok" where it keeps limits and clearance).
        band_cells: grid angles either side that the band covers.
        why_none: (k,) where no angle works: the reason at the angle of the largest joint margin;
            "elbow band" where angles work but none with the band's room; "ok" elsewhere.
    """

    psi_rad: np.ndarray
    ok: np.ndarray
    margin_rad: np.ndarray
    reason: np.ndarray
    band_cells: int
    why_none: np.ndarray

    def free_range_rad(self, pose: int, cell: int) -> tuple[float, float]:
        """``(below, above)`` [rad]: how far the elbow may turn from grid angle ``cell`` at ``pose``
        each way keeping limits and clearance (a grid's resolution; a full turn: ``(pi, pi)``)."""
        plain = self.reason[pose] == "ok"
        P = plain.size
        if plain.all():
            return float(np.pi), float(np.pi)
        step = 2 * np.pi / P
        up = next((k for k in range(1, P) if not plain[(cell + k) % P]), P) - 1
        down = next((k for k in range(1, P) if not plain[(cell - k) % P]), P) - 1
        return down * step, up * step


def elbow_table(session: SessionArm, q_leg_rad: npt.ArrayLike, n_psi: int = 72) -> ElbowTable:
    """Sweep ``n_psi`` elbow angles at each pose (k, n) [rad] on the session's branch (see :class:`ElbowTable`)."""
    q = np.atleast_2d(np.asarray(q_leg_rad, dtype=float))
    k = q.shape[0]
    grid = np.linspace(-np.pi, np.pi, int(n_psi), endpoint=False)
    pose = np.repeat(np.arange(k), grid.size)
    Q = q[pose]
    # the flange targets' IK data and the limb's capsules once per pose (the same numbers as per row)
    prep = prepare_targets(session.arm, session.flange_targets(q), session.branch)
    q_arm = branch_solution(session.arm, None, session.branch, np.tile(grid, k), prep.rows(pose))
    legs = LegCapsules(session, q)
    margin, _, reason = session.evaluate(Q, q_arm, lambda rows: legs.at(pose[rows]))
    reason = reason.reshape(k, grid.size)
    plain = reason == "ok"
    margin = margin.reshape(k, grid.size)
    cells = int(np.ceil(session.band_rad / (2 * np.pi / grid.size) - 1e-9))
    ok, least = plain.copy(), margin.copy()
    for c in range(1, cells + 1):
        for shift in (c, -c):
            ok &= np.roll(plain, shift, axis=1)
            least = np.minimum(least, np.roll(margin, shift, axis=1))
    rows = np.arange(k)
    why = np.where(plain.any(axis=1), "elbow band", reason[rows, np.argmax(margin, axis=1)])
    why = np.where(ok.any(axis=1), "ok", why).astype(str)
    return ElbowTable(grid, ok, np.where(ok, least, -np.inf), reason, cells, why)


def pose_states(
    session: SessionArm, q_leg_rad: npt.ArrayLike, n_psi: int = 72
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The measurer's state at each pose on the session's branch: the elbow angle with most margin.

    Sweeps ``n_psi`` elbow angles (:func:`elbow_table`); among those that keep limits and
    clearance over the elbow band, the one with the largest joint margin. Returns
    ``psi (k,)`` [rad], ``q_arm (k, 7)`` [rad] (NaN where no elbow angle works) and the
    reason (k,) of the best elbow angle where none works ("elbow band" where angles work
    but none with the band's room around it).
    """
    q = np.atleast_2d(np.asarray(q_leg_rad, dtype=float))
    table = elbow_table(session, q, n_psi)
    return states_at(session, q, table, np.argmax(table.margin_rad, axis=1))


def states_at(
    session: SessionArm, q: np.ndarray, table: ElbowTable, cell: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(psi, q_arm, why)`` of the poses at grid angles ``cell`` (k,)."""
    rows = np.arange(q.shape[0])
    ok = table.ok[rows, cell]
    why = np.where(ok, "ok", np.where(table.why_none == "ok", "elbow band", table.why_none)).astype(str)
    psi = np.where(ok, table.psi_rad[cell], np.nan)
    q_arm = np.full((q.shape[0], 7), np.nan)
    if ok.any():
        q_arm[ok] = session.solve(q[ok], psi[ok])
    return psi, q_arm, why
