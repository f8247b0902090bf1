"""Plan a lab session: the pose list that best determines the calibration, with its certificate.

1. A candidate pool biased toward the limb's joint limits (:mod:`.candidates`);
2. kept where the measurer can follow the foot and the bodies keep clear
   (:mod:`.workspace`);
3. the identification problem of the setup on the feasible pool (the
   calibration core's Jacobian, noise weighting, priors and datum: the
   planner never re-derives it), one information block per candidate;
4. greedy selection on the criterion, improved by exchange (:mod:`.selection`) and,
   for D, by exchange-polished roundings of the relaxation (:mod:`.relaxation_rounding`);
5. a certified upper bound on log det over all designs of that size drawn
   from the pool (:mod:`.design_bound`): every plan reports its D-efficiency;
6. baselines side by side: random feasible poses and the paper's recipe
   (the joint-box corners shrunk by a margin, kept where feasible);
7. predicted std of every parameter, against the plan size if asked;
8. distinct poses: any two at least ``[plan] min_separation_deg`` apart
   (:mod:`.pose_separation`);
9. a lab-ready order (:mod:`.travel_order`); with ``session=True``, a runnable
   session instead: one measurer branch, every move checked, the order of least
   time, repairs priced in D-efficiency (:mod:`.session_chaining`); resumed
   (``keep``) on the bolt-up of the kept poses (:mod:`.resume`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError, IdentifiabilityError
from optcal.files.setup_file import Setup
from optcal.identification.design_information import DesignInformation, design_information
from optcal.identification.identification_problem import IdentificationProblem
from optcal.kinematics.forward_kinematics import fastest_backend, fk
from optcal.option_words import option
from optcal.planners.design.design_arguments import CRITERIA
from optcal.planners.design.design_bound import Bound, start_bound
from optcal.planners.design.design_memo import Started, frozen
from optcal.planners.design.greedy_design import random_design
from optcal.planners.plan.plan_design import design_problem, optimised_design, size_sweep, summarise_design
from optcal.planners.plan.plan_result import DesignSummary, KeptPoses, SessionPlan, SizeSweep, TravelLength
from optcal.planners.plan.plan_settings import PlanSettings, plan_settings
from optcal.planners.plan.pose_separation import separate_poses
from optcal.planners.pool.feasible_pool import FeasiblePool, feasible_pool, without_poses
from optcal.planners.pool.paper_recipe import corner_poses
from optcal.planners.pool.shared_workspace import shared_workspace
from optcal.planners.session.travel_order import path_length, travel_order

if TYPE_CHECKING:  # types only: the chaining (and the session's modules, 0.1-0.2 s) load when a session is asked for
    from optcal.planners.session.resume import Resume
    from optcal.planners.session.runnable_session import RunnableSession

__all__ = ["plan_session"]


def _check_plan_arguments(
    n_poses: object, criterion: str, test_poses_rad: npt.ArrayLike | None, sweep: tuple[int, int] | None
) -> None:
    if isinstance(n_poses, bool) or not isinstance(n_poses, int | np.integer) or n_poses < 1:
        raise ArgumentError("n_poses", f"must be a whole number >= 1, got {n_poses!r}")
    if criterion not in CRITERIA:
        raise ArgumentError("criterion", f"must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if criterion == "G" and test_poses_rad is None:
        raise ArgumentError(
            "criterion",
            "G needs --test-poses FILE (test_poses_rad in Python): the poses where the calibrated model matters",
        )
    if sweep is not None:
        lo, hi = sweep
        if not 1 <= lo <= hi:
            raise ArgumentError("sweep", f"must be (MIN, MAX) poses with 1 <= MIN <= MAX, got {sweep!r}")


def _silent(step: str, done: int, total: int) -> None:
    """No progress report."""


def plan_session(
    setup: Setup,
    n_poses: int,
    pool_size: int = 20000,
    criterion: str = "D",
    seed: int = 0,
    test_poses_rad: npt.ArrayLike | None = None,
    sweep: tuple[int, int] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    backend: str | None = None,
    session: bool = False,
    keep_q_rad: npt.ArrayLike | None = None,
    resume: Resume | None = None,
) -> SessionPlan:
    """Plan ``n_poses`` measurement poses for the setup (see the module docstring).

    ``session``: chain the poses into a runnable session (:func:`.session_chaining.chain_design`):
    the measuring order, ``q_measurer_rad`` and the design come from it.

    ``keep_q_rad`` (k, n): poses already measured, forced into the design: their
    information blocks are folded into the prior information F0 (so the selection, the
    bound, the baselines and every reported std and criterion include them) and the
    ``n_poses`` new poses are chosen from the pool; with ``session`` the new poses are
    chained on the kept poses' bolt-up (``resume``, :func:`.resume.resume_from`: their branch,
    from the last kept pose back to where they began, at the estimate) when the measurer can
    follow there, else from home, a new bolt-up (``plan.kept.session_start`` says which).

    ``backend`` evaluates the pool's information blocks (default: the fastest
    available for the pool size, :func:`optcal.kinematics.forward_kinematics.fastest_backend`).
    ``progress(step, done, total)``, if given, hears of each step.
    """
    _check_plan_arguments(n_poses, criterion, test_poses_rad, sweep)
    say = progress or _silent
    times: dict[str, float] = {}
    chain, settings = setup.chain, plan_settings(setup)
    pool = _candidates(setup, n_poses, pool_size, seed, keep_q_rad, say, times)
    problem, info, kept, test_blocks = _information(setup, pool, n_poses, backend, keep_q_rad, resume, test_poses_rad,
                                                    say, times)
    F0, blocks = info.F0, frozen(info.blocks)  # the remembered calls below digest the pool's blocks once

    say("selection and bound", 0, 1)
    with Started[Bound]() as started:  # the bounds on another core while the selection runs here
        corners, corner_ok = _recipe_corners(setup, settings, blocks, F0, n_poses, pool.size, started)
        picked, bound = optimised_design(blocks, n_poses, F0, criterion, test_blocks, seed, times, started)
        picked, n_separated = separate_poses(
            pool.q_rad, info.blocks, F0, picked, settings.min_separation_rad, None if kept is None else kept.q_rad
        )
        say("selection and bound", 1, 1)
        baselines = _baselines(info, corners, corner_ok, bound, n_poses, pool.size, seed, started, say, times)

    sweep_out = None if sweep is None else _size_sweep(info, F0, criterion, test_blocks, sweep, say, times)
    final, runnable, kept, travel = _measuring_order(
        setup, pool, info, F0, picked, bound, settings, kept, resume, session, say, times
    )
    q_plan = pool.q_rad[final]
    T_world_base, T_foot_tool = setup.planning_frames()
    T_pred = T_world_base @ fk(chain, q_plan) @ T_foot_tool
    summary = summarise_design("optimised", info, final, bound)
    summary = replace(summary, indices=pool.index[final])
    pool_summary = replace(pool.summary, backend=problem.backend, paper_recipe_feasible_corners=int(corner_ok.sum()))
    return SessionPlan(
        setup,
        q_plan,
        pool.q_measurer_rad[final] if runnable is None else runnable.q_measurer_rad,
        T_pred,
        summary,
        tuple(baselines),
        bound,
        criterion,
        pool_summary,
        sweep_out,
        travel,
        info,
        seed,
        times,
        runnable,
        kept,
        n_separated,
        _labels(runnable, kept, len(final)),
    )


def _labels(runnable: RunnableSession | None, kept: KeptPoses | None, k: int) -> tuple[str, ...]:
    """The new poses' labels (:func:`.plan_chaining.plan_labels`): none without a session or kept poses."""
    if runnable is None and kept is None:
        return ()
    from optcal.planners.plan.plan_chaining import plan_labels

    return plan_labels(runnable, kept, k)


def _candidates(
    setup: Setup,
    n_poses: int,
    pool_size: int,
    seed: int,
    keep_q_rad: npt.ArrayLike | None,
    say: Callable[[str, int, int], None],
    times: dict[str, float],
) -> FeasiblePool:
    """The feasible candidate pool, the kept poses left out of it; at least ``n_poses`` or an error."""
    t = time.perf_counter()
    pool = feasible_pool(
        setup, pool_size, seed, progress=lambda done, total: say("candidate pool: feasibility", done, total)
    )
    times["pool and feasibility"] = time.perf_counter() - t
    if keep_q_rad is not None and np.ndim(keep_q_rad) == 2 and np.shape(keep_q_rad)[1] == setup.chain.n_joints:
        pool = without_poses(pool, keep_q_rad)  # a new pose is a new pose, not a repeat
    if pool.size < n_poses:
        why = ", ".join(f"{v} {k}" for k, v in pool.summary.failed.items())
        raise IdentifiabilityError(
            f"only {pool.size} of {pool_size} candidates are feasible ({why}); ask for fewer poses, a larger "
            f"{option('pool_size')}, or move the limb base ([base] xyz_m) within the measurer's reach"
        )
    return pool


def _information(
    setup: Setup,
    pool: FeasiblePool,
    n_poses: int,
    backend: str | None,
    keep_q_rad: npt.ArrayLike | None,
    resume: Resume | None,
    test_poses_rad: npt.ArrayLike | None,
    say: Callable[[str, int, int], None],
    times: dict[str, float],
) -> tuple[IdentificationProblem, DesignInformation, KeptPoses | None, np.ndarray | None]:
    """The pool's design problem and information blocks, the kept poses folded into F0, and the test
    poses' blocks: ``(problem, info, kept, test_blocks)``; an error when ``n_poses`` cannot determine
    the identifiable parameters."""
    chain = setup.chain
    t = time.perf_counter()
    say("information blocks", 0, 1)
    backend = fastest_backend(pool.size) if backend is None else backend
    problem = design_problem(setup, pool.q_rad, backend)
    info = design_information(problem)
    est = info.estimated
    minimum = (est.size - len(problem.prior_index)) // problem.rows_per_pose + 1
    kept = None
    if keep_q_rad is not None:
        q_keep = np.asarray(keep_q_rad, dtype=float)
        if q_keep.ndim != 2 or q_keep.shape[1] != chain.n_joints or q_keep.shape[0] < 1:
            raise ArgumentError("keep", f"must be poses (k, {chain.n_joints}) of the limb, got shape {q_keep.shape}")
        rows = info.evaluated(q_rad=q_keep).blocks.reshape(-1, est.size)
        info = replace(info, prior_rows=np.vstack([info.prior_rows, rows]))  # the kept poses folded into F0
        minimum = max(1, minimum - q_keep.shape[0])
        kept = KeptPoses(q_keep, labels=() if resume is None else resume.labels,
                         branch_from=None if resume is None else resume.branch_from)
    if n_poses < minimum:
        raise IdentifiabilityError(
            f"{n_poses} poses cannot determine the {est.size} identifiable parameters "
            f"({problem.rows_per_pose} rows per pose): plan at least {minimum} poses (30-64 for useful precision)"
        )
    test_blocks = None
    if test_poses_rad is not None:
        test_blocks = info.evaluated(q_rad=test_poses_rad).blocks
    times["information blocks"] = time.perf_counter() - t
    say("information blocks", 1, 1)
    return problem, info, kept, test_blocks


def _recipe_corners(
    setup: Setup,
    settings: PlanSettings,
    blocks: np.ndarray,
    F0: np.ndarray,
    n_poses: int,
    pool_size: int,
    started: Started[Bound],
) -> tuple[np.ndarray, np.ndarray]:
    """The paper recipe's corners and which are feasible; the bound of that size started (when it is
    another size than the plan's and at least 3 corners are feasible)."""
    chain = setup.chain
    corners = corner_poses(chain.lower_rad, chain.upper_rad, max(settings.joint_margin_rad, np.deg2rad(5.0)))
    corner_ok = shared_workspace(setup, corners).ok
    k_c = int(corner_ok.sum())
    if k_c >= 3 and k_c != n_poses:
        start_bound(started, "paper recipe bound", blocks, min(k_c, pool_size), F0)
    return corners, corner_ok


def _baselines(
    info: DesignInformation,
    corners: np.ndarray,
    corner_ok: np.ndarray,
    bound: Bound,
    n_poses: int,
    pool_size: int,
    seed: int,
    started: Started[Bound],
    say: Callable[[str, int, int], None],
    times: dict[str, float],
) -> list[DesignSummary]:
    """The baselines: random feasible poses, the paper's recipe where at least 3 of its corners are
    feasible (against the bound of its size, :func:`_recipe_corners`)."""
    t = time.perf_counter()
    say("baselines (random, paper recipe)", 0, 1)
    baselines = [summarise_design("random", info, random_design(pool_size, n_poses, seed), bound)]
    k_c = int(corner_ok.sum())
    if k_c >= 3:
        b_c = bound if k_c == n_poses else started.value("paper recipe bound")
        recipe = info.evaluated(q_rad=corners[corner_ok])
        baselines.append(summarise_design("paper recipe", recipe, np.arange(k_c), b_c))
    times["baselines"] = time.perf_counter() - t
    say("baselines (random, paper recipe)", 1, 1)
    return baselines


def _size_sweep(
    info: DesignInformation,
    F0: np.ndarray,
    criterion: str,
    test_blocks: np.ndarray | None,
    sweep: tuple[int, int],
    say: Callable[[str, int, int], None],
    times: dict[str, float],
) -> SizeSweep:
    """The predicted precision against the plan size (:func:`.plan_design.size_sweep`), timed."""
    t = time.perf_counter()
    say("size sweep", 0, 1)
    out = size_sweep(info, F0, criterion, test_blocks, sweep)
    times["sweep"] = time.perf_counter() - t
    say("size sweep", 1, 1)
    return out


def _measuring_order(
    setup: Setup,
    pool: FeasiblePool,
    info: DesignInformation,
    F0: np.ndarray,
    picked: np.ndarray,
    bound: Bound,
    settings: PlanSettings,
    kept: KeptPoses | None,
    resume: Resume | None,
    session: bool,
    say: Callable[[str, int, int], None],
    times: dict[str, float],
) -> tuple[np.ndarray, RunnableSession | None, KeptPoses | None, TravelLength]:
    """The picked poses in measuring order (the lab-ready travel order, or with ``session`` the
    runnable session's): ``(final pool rows, runnable session or None, kept, travel)``."""
    chain = setup.chain
    start = settings.home_rad if settings.home_rad is not None else (chain.lower_rad + chain.upper_rad) / 2
    q_sel = pool.q_rad[picked]
    order = travel_order(q_sel, start)
    travel = TravelLength(path_length(q_sel, start), path_length(q_sel[order], start))
    final = np.asarray(picked)[order]
    runnable = None
    if session:
        t = time.perf_counter()
        say("session: chaining the poses (every move checked)", 0, 1)
        from optcal.planners.plan.plan_chaining import chain_plan  # lazily: the session's modules

        runnable, final, kept = chain_plan(setup, pool, info, F0, picked, bound, settings, kept, resume)
        travel = TravelLength(travel.selection_order_rad, path_length(pool.q_rad[final], start))
        times["session"] = time.perf_counter() - t
        say("session: chaining the poses (every move checked)", 1, 1)
    return final, runnable, kept, travel
