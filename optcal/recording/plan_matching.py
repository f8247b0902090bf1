"""Plateaus matched to a planned session: each to the planned pose nearest in joints, and to its load.

The distance between two configurations is their largest joint difference
[rad]. A plateau farther than the tolerance from every planned pose is *far*.
A plan with loads (``plan.csv``'s ``k, k.1, k.2``) has several rows at one
pose; the plateaus at that pose are matched to its rows by their recorded
wrench (an optimal assignment of wrench differences), or, without a wrench
stream, in measuring order. A plateau left over at a pose already matched is
a *repeat*. Planned rows without a plateau are *missing*.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

__all__ = ["PlanMatch", "match_to_plan"]

MOMENT_ARM_M = 0.1  # a moment [N·m] weighs like a force [N] at this arm, in the load matching


@dataclass(frozen=True)
class PlanMatch:
    """The plateaus' places in a plan.

    Attributes:
        row: (P,) int: each plateau's plan row, -1 for a far plateau or a repeat.
        nearest: (P,) int: the plan row nearest in joints (also for far plateaus and repeats).
        distance_rad: (P,) the largest joint difference to that row [rad].
        status: (P,) ``"matched"``, ``"far"`` or ``"repeat"``.
        missing: plan rows no plateau matched.
    """

    row: np.ndarray
    nearest: np.ndarray
    distance_rad: np.ndarray
    status: tuple[str, ...]
    missing: np.ndarray


def match_to_plan(
    q_rad: npt.ArrayLike,
    plan_q_rad: npt.ArrayLike,
    tolerance_rad: float,
    wrench: npt.ArrayLike | None = None,
    plan_wrench: npt.ArrayLike | None = None,
) -> PlanMatch:
    """Match plateaus ``q_rad`` (P, n), in measuring order, to the plan's rows ``plan_q_rad`` (R, n).

    ``wrench`` (P, 6) and ``plan_wrench`` (R, 6): the recorded and planned loads in one frame's
    axes (either None: rows at one pose are taken in measuring order).
    """
    q = np.asarray(q_rad, dtype=float).reshape(-1, np.shape(plan_q_rad)[1])
    plan = np.asarray(plan_q_rad, dtype=float)
    _, group_of_row = np.unique(np.round(plan, 9), axis=0, return_inverse=True)
    group_of_row = group_of_row.ravel()
    dist = np.abs(q[:, None, :] - plan[None, :, :]).max(axis=2)  # (P, R)
    nearest = np.argmin(dist, axis=1) if plan.shape[0] else np.zeros(q.shape[0], int)
    d = dist[np.arange(q.shape[0]), nearest] if plan.shape[0] else np.full(q.shape[0], np.inf)
    row = np.full(q.shape[0], -1)
    status = ["far" if di > tolerance_rad else "repeat" for di in d]
    near_groups = group_of_row[nearest] if plan.shape[0] else np.zeros(0, int)
    use_wrench = wrench is not None and plan_wrench is not None
    for g in np.unique(near_groups[d <= tolerance_rad]) if plan.shape[0] else ():
        plateaus = np.flatnonzero((near_groups == g) & (d <= tolerance_rad))
        rows = np.flatnonzero(group_of_row == g)
        if use_wrench:
            scale = np.array([1, 1, 1, 1 / MOMENT_ARM_M, 1 / MOMENT_ARM_M, 1 / MOMENT_ARM_M])
            diff = (np.asarray(wrench)[plateaus, None, :] - np.asarray(plan_wrench)[None, rows, :]) * scale
            cost = np.linalg.norm(diff, axis=2) + dist[np.ix_(plateaus, rows)]
            pi, ri = linear_sum_assignment(cost)
        elif rows.size == 1:  # one row: the plateau nearest in joints
            pi, ri = np.array([int(np.argmin(d[plateaus]))]), np.array([0])
        else:  # several loads at one pose, no wrench recorded: measuring order
            k = min(plateaus.size, rows.size)
            pi, ri = np.arange(k), np.arange(k)
        for a, b in zip(pi, ri, strict=True):
            row[plateaus[a]] = rows[b]
            status[plateaus[a]] = "matched"
    missing = np.setdiff1d(np.arange(plan.shape[0]), row[row >= 0])
    return PlanMatch(row, nearest, d, tuple(status), missing)
