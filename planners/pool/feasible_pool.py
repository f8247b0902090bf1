"""The feasible candidate pool: candidates near the limb's limits, kept where the measurer can follow.

Planning, scoring (the optimised plan it compares with, the poses to add) and
the adaptive session draw their poses from the same pool:
:func:`optcal.planners.pool.candidates.candidate_pool` inside the limits minus
``[plan] joint_margin_deg``, checked by :func:`optcal.planners.pool.shared_workspace.shared_workspace`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError, SetupError
from optcal.files.json_document import JsonObject
from optcal.files.setup_file import Setup
from optcal.planners.design.design_memo import remembered_per_setup
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.pool.candidates import candidate_pool
from optcal.planners.pool.prior_corners import corner_setup, prior_corners
from optcal.planners.pool.shared_workspace import REASON_WORDS, Feasibility, shared_workspace

__all__ = ["MAX_POOL", "FeasiblePool", "PoolSummary", "feasible_pool", "without_poses"]

MAX_POOL = 5_000_000  # candidates; a 1e6 pool takes ~1 min and ~2 GB here


@dataclass(frozen=True)
class PoolSummary:
    """How the candidate pool fared.

    Attributes:
        size: candidates drawn.
        feasible: how many lie in the shared workspace.
        failed: reason (in words) -> count of candidates that failed for it.
        feasible_by_source: pool part (corners, faces, uniform, sobol) -> feasible count.
        reachability: how the measurer's reach was decided (closed form or numeric).
        clearance_checked: whether capsule models were available for both bodies.
        backend: what computed the pool's information blocks (set by the planner), or None.
        paper_recipe_feasible_corners: the paper recipe's corners in the shared workspace, or None.
    """

    size: int
    feasible: int
    failed: dict[str, int]
    feasible_by_source: dict[str, int]
    reachability: str
    clearance_checked: bool
    backend: str | None = None
    paper_recipe_feasible_corners: int | None = None

    @property
    def feasible_fraction(self) -> float:
        return self.feasible / self.size if self.size else 0.0

    def to_json(self) -> JsonObject:
        return {
            "size": self.size,
            "feasible": self.feasible,
            "feasible_fraction": self.feasible_fraction,
            "failed": dict(self.failed),
            "feasible_by_source": dict(self.feasible_by_source),
            "reachability": self.reachability,
            "clearance_checked": self.clearance_checked,
            "backend": self.backend,
            "paper_recipe_feasible_corners": self.paper_recipe_feasible_corners,
        }


@dataclass(frozen=True)
class FeasiblePool:
    """The feasible part of a candidate pool.

    Attributes:
        q_rad: (M, n) feasible limb configurations [rad], in pool order.
        q_measurer_rad: (M, n_measurer) the measurer's configuration with most margin at each [rad].
        index: (M,) their rows in the whole pool.
        feasibility: the verdict on the whole pool.
        summary: sizes and why candidates failed.
    """

    q_rad: np.ndarray
    q_measurer_rad: np.ndarray
    index: np.ndarray
    feasibility: Feasibility
    summary: PoolSummary

    @property
    def size(self) -> int:
        return int(self.q_rad.shape[0])


@remembered_per_setup("progress")  # a plan and its score draw one pool (design_memo.py)
def feasible_pool(
    setup: Setup, pool_size: int, seed: int = 0, progress: Callable[[int, int], None] | None = None
) -> FeasiblePool:
    """Draw ``pool_size`` candidates (seeded) and keep those in the setup's shared workspace."""
    if isinstance(pool_size, bool) or not isinstance(pool_size, int | np.integer):
        raise ArgumentError("pool_size", f"must be a whole number of candidates, got {pool_size!r}")
    if not 1 <= pool_size <= MAX_POOL:
        raise ArgumentError("pool_size", f"must be between 1 and {MAX_POOL} candidates, got {pool_size}")
    chain = setup.chain
    margin = plan_settings(setup).joint_margin_rad
    narrow = np.flatnonzero(chain.lower_rad + margin > chain.upper_rad - margin)
    if narrow.size:
        j = chain.joint_names[int(narrow[0])]
        raise SetupError(
            f"{setup.path}: [plan] joint_margin_deg = {np.rad2deg(margin):g} leaves no range for joint {j} "
            f"(limits [{np.rad2deg(chain.lower_rad[narrow[0]]):g}, {np.rad2deg(chain.upper_rad[narrow[0]]):g}] deg); "
            "give a smaller margin"
        )
    q_pool, source = candidate_pool(chain.lower_rad, chain.upper_rad, int(pool_size), margin, seed)
    feas = _at_prior_corners(setup, q_pool, shared_workspace(setup, q_pool, progress=progress))
    ok = np.flatnonzero(feas.ok)
    summary = PoolSummary(
        size=int(pool_size),
        feasible=int(ok.size),
        failed={REASON_WORDS.get(k, k): int(v) for k, v in feas.counts().items() if k != "ok"},
        feasible_by_source={str(s): int(np.sum(feas.ok & (source == s))) for s in sorted(set(source.tolist()))},
        reachability=feas.method,
        clearance_checked=feas.clearance_checked,
    )
    return FeasiblePool(q_pool[ok], feas.q_measurer_rad[ok], ok, feas, summary)


def _at_prior_corners(setup: Setup, q_pool: np.ndarray, feas: Feasibility) -> Feasibility:
    """The verdict with the candidates feasible at the nominal but not on every prior corner's robot
    (any elbow angle, any branch there: the session then holds one) refused, as "prior corner"."""
    corners = prior_corners(setup, plan_settings(setup).robust_k)
    ok, reason = feas.ok.copy(), feas.reason.astype(object)
    for c in range(corners.n_corners):
        rows = np.flatnonzero(ok)
        if rows.size == 0:
            break
        other = corner_setup(setup, corners.names, corners.theta[c])
        bad = rows[~shared_workspace(other, q_pool[rows] + corners.offsets_rad(setup, c)).ok]
        ok[bad], reason[bad] = False, "prior corner"
    return replace(feas, ok=ok, reason=reason.astype(str))


def without_poses(pool: FeasiblePool, q_rad: npt.ArrayLike, tol_rad: float = 1e-9) -> FeasiblePool:
    """The pool less its candidates at any of the poses ``q_rad`` (k, n) (within ``tol_rad`` per joint):
    a pose measured already is not a new pose."""
    q = np.asarray(q_rad, dtype=float).reshape(-1, pool.q_rad.shape[1])
    new = ~np.any(np.all(np.abs(pool.q_rad[:, None, :] - q[None]) < tol_rad, axis=2), axis=1)
    return replace(pool, q_rad=pool.q_rad[new], q_measurer_rad=pool.q_measurer_rad[new], index=pool.index[new])
