"""Chain a plan's design into its session: from home, or resumed on the kept poses' bolt-up.

With kept poses (``optcal plan --keep``) the new poses are chained as the rest
of the kept session (:mod:`optcal.planners.session.resume`: its measurer
branch, from the last kept pose back to where it began, at the estimate and on
the nominal model); when no such chain exists the session starts from home, a
new bolt-up (re-bolting changes the tool frame), and a warning says so. The new
poses' labels follow the kept rows' (measured or not yet), never the same.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.errors import SetupError
from optcal.files.setup_file import Setup
from optcal.planners.session.resume import next_labels, other_branch_poses
from optcal.planners.session.runnable_session import SessionError
from optcal.planners.session.session_chaining import chain_design

if TYPE_CHECKING:
    from optcal.identification.design_information import DesignInformation
    from optcal.planners.design.design_bound import Bound
    from optcal.planners.plan.plan_result import KeptPoses
    from optcal.planners.plan.plan_settings import PlanSettings
    from optcal.planners.pool.feasible_pool import FeasiblePool
    from optcal.planners.session.resume import Resume
    from optcal.planners.session.runnable_session import RunnableSession

__all__ = ["chain_plan", "plan_labels"]


def plan_labels(runnable: RunnableSession | None, kept: KeptPoses | None, k: int) -> tuple[str, ...]:
    """The new poses' labels: the session's, else after the kept ones', else none (1..k)."""
    if runnable is not None:
        return runnable.labels
    return () if kept is None else tuple(next_labels(kept.labels, k))


def chain_plan(
    setup: Setup,
    pool: FeasiblePool,
    info: DesignInformation,
    F0: npt.NDArray[np.float64],
    picked: npt.NDArray[np.int64],
    bound: Bound,
    settings: PlanSettings,
    kept: KeptPoses | None,
    resume: Resume | None,
) -> tuple[RunnableSession, npt.NDArray[np.int64], KeptPoses | None]:
    """``(session, final rows, kept)``: the design chained, resumed on the kept poses' bolt-up when
    given (from the last kept pose back to where they began), else from home."""
    n_params = info.estimated.size
    sep = settings.min_separation_rad
    if kept is not None:
        r = resume
        where = dict(start_rad=kept.q_rad[-1], end_rad=kept.q_rad[0] if settings.home_rad is None else
                     settings.home_rad)
        if r is not None:
            where = dict(start_rad=r.start_rad, end_rad=r.end_rad, branch=r.branch, start_psi=r.start_psi,
                         offset_rad=r.offset_rad, also_at=None if r.setup is setup else setup)
        at = setup if r is None else r.setup
        labels = next_labels(kept.labels, len(picked))
        try:
            runnable, final = chain_design(at, pool.q_rad, info.blocks, F0, picked, bound, n_params,
                                           min_separation_rad=sep, **where)
            runnable = replace(runnable, pose_labels=labels[: runnable.n_poses], notes=_rebolt_notes(r, pool, picked))
            return runnable, final, replace(kept, session_start="last kept pose")
        except (SetupError, SessionError):
            kept = replace(kept, session_start="home")
    runnable, final = chain_design(setup, pool.q_rad, info.blocks, F0, picked, bound, n_params,
                                   min_separation_rad=sep)
    if kept is not None:
        labels = next_labels(kept.labels, runnable.n_poses)
        runnable = replace(runnable, pose_labels=labels, warnings=(*runnable.warnings, (
            "the session cannot go on from the last kept pose on its bolt-up: it starts from home, a new "
            "bolt-up (re-bolting changes the tool frame: calibrate it as a new session)")))
    return runnable, final, kept


def _rebolt_notes(resume: Resume | None, pool: FeasiblePool, picked: npt.NDArray[np.int64]) -> tuple[str, ...]:
    """A note naming the design poses only another measurer branch reaches (a new session, a re-bolt)."""
    if resume is None:
        return ()
    other = other_branch_poses(resume, pool.q_rad[picked])
    if not other.any():
        return ()
    return (
        f"{int(other.sum())} pose(s) of the design need another measurer branch: they were replaced; measuring "
        "them needs a new session (re-bolting the flange changes the tool frame: calibrate it as its own session)",
    )
