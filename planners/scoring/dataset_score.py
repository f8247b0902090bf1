"""Score an existing dataset: how good it is, what it cannot identify, what to add.

On the setup's identification problem at the data's poses (at the calibrated
estimate when the file has measurements, else at the nominal model):
- the observability indices and the identifiability (rank, directions in words);
- every parameter's predicted std from the noise model and priors (null where
  nothing determines it);
- D-efficiency against the planner's certified bound for designs of the same size
  from the feasible pool (when the setup has a measurer): no plan of that size can
  do better than the bound, so it says how much any plan could gain; with
  ``compare_plan`` also against an optimised plan of the same size (as ``optcal plan``
  would choose: greedy, exchange and 32 roundings, ~1 s of CPU more);
- the weakest parameter directions; each pose's leverage (how much the
  precision drops without it); the best feasible poses to add;
- with measurements: the residual-based noise estimate, outliers and whether
  the noise model is consistent with the residuals (:mod:`optcal.results.noise_check`);
- optionally a Monte Carlo of the same poses (empirical against predicted std).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, TypedDict

import numpy as np

from optcal.errors import ArgumentError, IdentifiabilityError, SolverError
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.identification.design_information import (
    DesignInformation,
    design_information,
    information_matrix,
    predicted_covariance,
)
from optcal.identification.identifiability import Identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.problem_from_setup import build_problem
from optcal.option_words import option
from optcal.planners.design.design_bound import d_efficiency, d_optimal_bound
from optcal.planners.design.greedy_design import greedy
from optcal.planners.plan.plan_design import optimised_design
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.pool.candidates import candidate_pool
from optcal.planners.pool.feasible_pool import FeasiblePool, feasible_pool
from optcal.planners.pool.shared_workspace import REASON_WORDS, shared_workspace
from optcal.planners.scoring.score_result import (
    DatasetScore,
    Efficiency,
    MeasurementCheck,
    PoseLeverage,
    PosesToAdd,
    WeakDirection,
)

if TYPE_CHECKING:  # a type only: a pose list's score needs no calibration result
    from optcal.results.calibration_result import CalibrationResult

__all__ = ["MAX_MONTE_CARLO", "DatasetScore", "Progress", "score_dataset"]

Progress = Callable[[str, int, int], None]
"""``progress(step, done, total)``: hears of each step of the scoring."""

def _weakest(info: DesignInformation) -> tuple[WeakDirection, ...]:
    """The three smallest singular directions of the column-scaled J."""
    J = info.jacobian()
    norms = np.linalg.norm(J, axis=0)
    _, s, Vt = np.linalg.svd(J / np.where(norms > 0, norms, 1.0), full_matrices=False)
    out = []
    for k in range(1, min(3, s.size) + 1):
        v = Vt[-k]
        top = np.argsort(-np.abs(v))[:4]
        out.append(WeakDirection(float(s[-k]), {info.names[j]: float(v[j]) for j in top if abs(v[j]) > 0.05}))
    return tuple(out)


def _leverage(info: DesignInformation, labels: Sequence[str]) -> tuple[PoseLeverage, ...]:
    """What removing each pose costs: log det drop (determinant lemma) and the worst std increase."""
    F = info.information()
    C = info.covariance()
    if C is None:  # the determined parameters are determined: never singular but by round-off
        raise SolverError("the information matrix of the determined parameters is singular: no leverage")
    B = info.blocks
    H = B @ C @ np.swapaxes(B, 1, 2)
    sign, ld = np.linalg.slogdet(np.eye(B.shape[1]) - H)
    drop = np.where(sign > 0, -ld, np.inf)
    std0 = np.sqrt(np.diag(C))
    rows = []
    for i in range(info.n_poses):
        if np.isfinite(drop[i]) and drop[i] < 30.0:
            std_i = np.sqrt(np.diag(np.linalg.inv(F - B[i].T @ B[i])))
            j = int(np.argmax(std_i / std0))
            rows.append(
                PoseLeverage(labels[i], i, float(drop[i]), float(100 * (std_i[j] / std0[j] - 1)), info.names[j])
            )
        else:  # indispensable: without it the data lose a parameter (log det -> -inf)
            rows.append(
                PoseLeverage(
                    labels[i], i, None, None, "indispensable: without this pose the data lose a parameter"
                )
            )
    return tuple(sorted(rows, key=lambda e: -np.inf if e.log_det_drop is None else -e.log_det_drop))


MAX_MONTE_CARLO = 10_000  # simulated sessions: each is one fit (10 000 take minutes; more say nothing new)


class _PoolFindings(TypedDict, total=False):
    """What the candidate pool says of a dataset (the :class:`DatasetScore` fields of that name)."""

    in_shared_workspace: int | None
    outside_workspace: tuple[str, ...]
    efficiency: Efficiency | None
    add: PosesToAdd | None
    add_note: str | None
    efficiency_note: str | None


def _check_score_arguments(add: object, pool_size: object, monte_carlo_runs: object, compare_plan: object) -> None:
    if not isinstance(compare_plan, bool | np.bool_):
        raise ArgumentError("compare_plan", f"must be True or False, got {compare_plan!r}")
    for name, v in (("add", add), ("monte_carlo_runs", monte_carlo_runs)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ArgumentError(name, f"must be a whole number >= 0, got {v!r}")
    if isinstance(monte_carlo_runs, int | np.integer) and monte_carlo_runs > MAX_MONTE_CARLO:
        raise ArgumentError(
            "monte_carlo_runs", f"must be at most {MAX_MONTE_CARLO} (each is a fit; the std of a std over n runs is "
            f"1/sqrt(2n): 0.7 % at the cap), got {monte_carlo_runs!r}"
        )
    if isinstance(pool_size, bool) or not isinstance(pool_size, int | np.integer) or pool_size < 1:
        raise ArgumentError("pool_size", f"must be a whole number >= 1, got {pool_size!r}")


def _pool_blind_spots(info: DesignInformation, pool_info: DesignInformation | None) -> list[str]:
    """Parameters the dataset determines that no candidate of the pool carries information on."""
    if pool_info is None or not pool_info.n_poses:
        return []
    seen = np.abs(pool_info.blocks).max(axis=(0, 1)) > 0
    reg = info.problem.parameters
    return [reg[i].name for j, i in enumerate(info.estimated) if not seen[j]]


def _calibrated(
    setup: Setup, poses: PoseSet, say: Progress
) -> tuple[
    CalibrationResult | None, IdentificationProblem, np.ndarray, Identifiability | None, bool, str | None
]:
    """``(calibration or None, problem, x, identifiability or None, measured, note)``: a measurement
    file calibrated (scored at its estimate), else the pose list at the nominal model."""
    measured = poses.T_world_tool is not None
    result: CalibrationResult | None = None
    note: str | None = None
    if measured:
        # lazily: a pose list needs no solver (scipy.optimize)
        from optcal.solvers.calibration import solve_calibration

        say("calibration", 0, 1)
        try:
            result = solve_calibration(setup, poses)
        except IdentifiabilityError as err:  # the score exists to diagnose such data: go on at the nominal model
            note = f"not calibrated ({err}); scored as a pose list at the nominal model"
            measured = False
    if result is not None:
        return result, result.problem, result.x, result.identifiability, measured, note
    # the pose list as calibrate would see it: its loads (wrench columns) and gravity too, or
    # the compliances it determines under load would read as undetermined
    problem = build_problem(setup, poses)
    return None, problem, problem.zero(), None, measured, note


def _std_after(
    info: DesignInformation, all_blocks: np.ndarray, picked: np.ndarray
) -> dict[str, float | None]:
    """Predicted stds [deg, mm] of the determined parameters from the ``picked`` rows of ``all_blocks``."""
    F = information_matrix(all_blocks[picked], info.F0)
    return info.std_table(predicted_covariance(F), every_parameter=True)


def _efficiency(
    info: DesignInformation,
    pool_info: DesignInformation,
    pool: FeasiblePool,
    n: int,
    measured: bool,
    pool_size: int,
    seed: int,
    compare_plan: bool,
) -> Efficiency:
    """D-efficiency of the dataset against the certified bound and, with ``compare_plan``, an optimised
    plan of its size (as ``optcal plan``: its selection, the bound computed meanwhile on another core)."""
    best = None
    if compare_plan:
        best, bound = optimised_design(pool_info.blocks, n, info.F0, seed=seed)
    else:  # the same call as the plan's (optimised_design's): one remembered bound
        bound = d_optimal_bound(pool_info.blocks, n, F0=info.F0)
    # compare the dataset at the nominal model too
    nominal_ld = info.evaluated(x=info.problem.zero()).log_det() if measured else info.log_det()
    m = info.estimated.size
    ld_best = None if best is None else pool_info.log_det(best)
    return Efficiency(
        None if ld_best is None else float(np.exp((nominal_ld - ld_best) / m)),
        float(d_efficiency(nominal_ld, bound, m)),
        None if ld_best is None else float(d_efficiency(ld_best, bound, m)),
        bound.kind,
        pool_size,
        pool.size,
    )


def _against_the_pool(
    setup: Setup,
    poses: PoseSet,
    info: DesignInformation,
    measured: bool,
    add: int,
    pool_size: int,
    seed: int,
    compare_plan: bool,
    say: Progress,
    times: dict[str, float],
) -> _PoolFindings:
    """With a measurer: the shared workspace, the efficiency and the feasible poses to add (the
    :class:`DatasetScore` fields, by name)."""
    out: _PoolFindings = {"efficiency": None, "add": None, "add_note": None, "efficiency_note": None}
    t = time.perf_counter()
    pool = feasible_pool(setup, pool_size, seed, progress=lambda d, n: say("candidate pool: feasibility", d, n))
    times["pool and feasibility"] = time.perf_counter() - t
    own = shared_workspace(setup, poses.q_rad)
    out["in_shared_workspace"] = int(own.ok.sum())
    labels = info.problem.pose_labels
    out["outside_workspace"] = tuple(
        f"{labels[i]} ({REASON_WORDS.get(own.reason[i], own.reason[i])})" for i in np.flatnonzero(~own.ok)
    )
    pool_info = None
    if pool.size >= poses.n_poses or (add > 0 and pool.size >= add):
        pool_info = info.evaluated(q_rad=pool.q_rad, x=info.problem.zero())  # the pool lives at the nominal model
    blind = _pool_blind_spots(info, pool_info)
    if blind:
        out["efficiency_note"] = (
            f"no D-efficiency (neither the bound nor an optimised plan): the candidate pool's poses are unloaded and cannot "
            f"determine {', '.join(blind)} (the dataset's loads do); optcal plan with [plan] wrench_N / "
            "wrench_Nm plans loaded poses"
        )
    elif pool.size >= poses.n_poses and pool_info is not None:
        t = time.perf_counter()
        step = "optimised plan of the same size and bound" if compare_plan else "certified bound"
        say(step, 0, 1)
        out["efficiency"] = _efficiency(info, pool_info, pool, poses.n_poses, measured, pool_size, seed, compare_plan)
        times["optimised plan and bound" if compare_plan else "bound"] = time.perf_counter() - t
        say(step, 1, 1)
    if add > 0 and pool.size >= add and pool_info is not None:
        t = time.perf_counter()
        all_blocks = np.concatenate([info.blocks, pool_info.blocks])
        picked = greedy(all_blocks, info.n_poses + add, F0=info.F0, forced=np.arange(info.n_poses))
        new = np.array([i - info.n_poses for i in picked if i >= info.n_poses], dtype=int)
        out["add"] = PosesToAdd(
            pool.q_rad[new],
            pool.q_measurer_rad[new],
            _std_after(info, all_blocks, picked),
            setup.chain.joint_names,
            setup.planning_measurer().joint_names,
            tuple(setup.chain.prismatic.tolist()),
        )
        times["poses to add"] = time.perf_counter() - t
    elif add > 0:
        out["add_note"] = (
            f"only {pool.size} of {pool_size} candidates are feasible, fewer than the {add} poses asked for: "
            f"ask for fewer ({option('add')}) or a larger pool ({option('pool_size')})"
        )
    return out


def _within_the_limits(
    setup: Setup, info: DesignInformation, x: np.ndarray, add: int, pool_size: int, seed: int
) -> _PoolFindings:
    """Without a measurer: the poses to add chosen within the limb's joint limits only, and the note saying so."""
    chain = setup.chain
    q_pool, _ = candidate_pool(chain.lower_rad, chain.upper_rad, pool_size, plan_settings(setup).joint_margin_rad, seed)
    pool_info = info.evaluated(q_rad=q_pool, x=x)
    all_blocks = np.concatenate([info.blocks, pool_info.blocks])
    picked = greedy(all_blocks, info.n_poses + add, F0=info.F0, forced=np.arange(info.n_poses))
    new = np.array([i - info.n_poses for i in picked if i >= info.n_poses], dtype=int)
    to_add = PosesToAdd(
        q_pool[new], np.zeros((new.size, 0)), _std_after(info, all_blocks, picked), chain.joint_names, (),
        tuple(chain.prismatic.tolist()),
    )
    note = (
        "the setup names no measurer: the poses to add are chosen within the limb's joint limits only "
        "(reachability and clearance NOT checked; add measurer = ... to the setup to check them)"
    )
    return {"add": to_add, "add_note": note}


def score_dataset(
    setup: Setup,
    poses: PoseSet,
    add: int = 0,
    pool_size: int = 20000,
    monte_carlo_runs: int = 0,
    seed: int = 0,
    progress: Progress | None = None,
    compare_plan: bool = False,
) -> DatasetScore:
    """Score a pose list or measurement file (see the module docstring).

    ``compare_plan``: also plan an optimised plan of the same size and compare with it (the
    ``Efficiency`` figures None without it). ``progress(step, done, total)`` hears of each step.
    """
    _check_score_arguments(add, pool_size, monte_carlo_runs, compare_plan)
    compare_plan = bool(compare_plan)
    say: Progress = progress or (lambda step, done, total: None)
    times: dict[str, float] = {}
    t = time.perf_counter()
    result, problem, x, ident, measured, calibration_note = _calibrated(setup, poses, say)
    info = design_information(problem, x, ident)
    criteria = info.observability()
    C = info.covariance()
    times["problem and indices"] = time.perf_counter() - t
    checks = None
    if measured and result is not None:  # measured: calibrated
        checks = MeasurementCheck(
            result.noise_position_mm,
            result.noise_orientation_deg,
            result.noise_check,
            tuple(result.outlier_poses()),
            result.converged,
        )
    found: _PoolFindings = {
        "in_shared_workspace": None,
        "outside_workspace": (),
        "efficiency": None,
        "add": None,
        "add_note": None,
        "efficiency_note": None,
    }
    if setup.measurer is not None:
        found.update(_against_the_pool(setup, poses, info, measured, add, pool_size, seed, compare_plan, say, times))
    elif add > 0:
        t = time.perf_counter()
        found.update(_within_the_limits(setup, info, x, add, pool_size, seed))
        times["poses to add"] = time.perf_counter() - t
    mc = None
    if monte_carlo_runs > 0:
        from optcal.synthetic.monte_carlo import monte_carlo

        t = time.perf_counter()
        mc = monte_carlo(
            info.problem, monte_carlo_runs, x_true=x, seed=seed,
            progress=lambda d, n: say("Monte Carlo sessions", d, n),
        )
        times["monte carlo"] = time.perf_counter() - t
    return DatasetScore(
        setup=setup,
        source=poses.source,
        n_poses=poses.n_poses,
        measured=measured,
        use_orientation=bool(problem.use_orientation),
        information=info,
        identifiability=info.identifiability,
        criteria=criteria,
        predicted_std=info.std_table(C, every_parameter=True),
        weakest=_weakest(info),
        leverage=_leverage(info, problem.pose_labels),
        calibration_note=calibration_note,
        measurements=checks,
        calibration=result,
        monte_carlo=mc,
        seed=seed,
        pool_size=pool_size,
        timings_s=times,
        **found,
    )
