"""The design a plan is chosen on: the setup's identification problem at the pool's poses, the best
k poses of it (greedy, exchange, the relaxation's roundings) with the certified bound, a design's
summary, and the predicted precision against the plan size."""

from __future__ import annotations

import contextlib
import time

import numpy as np
import numpy.typing as npt

from optcal.files.setup_file import Setup
from optcal.identification.design_information import DesignInformation
from optcal.identification.identification_problem import IdentificationProblem
from optcal.planners.design.design_bound import Bound, d_efficiency, start_bound
from optcal.planners.design.design_memo import Started, frozen
from optcal.planners.design.fedorov_exchange import exchange
from optcal.planners.design.greedy_design import greedy
from optcal.planners.design.relaxation_rounding import round_relaxation
from optcal.planners.plan.plan_result import DesignSummary, SizeSweep

__all__ = ["design_problem", "optimised_design", "size_sweep", "summarise_design"]


def design_problem(setup: Setup, q_rad: npt.ArrayLike, backend: str = "numpy") -> IdentificationProblem:
    """The setup's identification problem at poses ``q_rad`` without measurements (a design)."""
    T_world_base, T_foot_tool = setup.planning_frames()
    if setup.parameters.group_indices("geom").size:
        backend = "numpy"  # faster here: geometry errors make a new chain at each evaluation
    return IdentificationProblem(
        setup.chain,
        setup.parameters,
        np.asarray(q_rad, dtype=float),
        T_world_base,
        T_foot_tool,
        setup.noise,
        backend=backend,
    )


def optimised_design(
    blocks: np.ndarray,
    k: int,
    F0: np.ndarray,
    criterion: str = "D",
    test_blocks: np.ndarray | None = None,
    seed: int = 0,
    times: dict[str, float] | None = None,
    started: Started[Bound] | None = None,
) -> tuple[np.ndarray, Bound]:
    """``(design (k,), bound)``: the pool's best k poses on ``criterion`` and the certified D bound.

    Greedy, then exchange; for D (and O1, which orders designs of one size as D does) also
    the relaxation's exchange-polished roundings, which start from the bound's weights. The
    bound does not depend on greedy and exchange: it is computed on another core meanwhile
    (:class:`~.design_memo.Started`, the same value bit for bit as computed here; a conic bound,
    up to 2000 candidates, here after them), added to ``started`` when given (the caller's other
    calls, run there too). ``times`` (if given)
    gets the seconds of "selection" and "bound" (the wait for the bound after exchange).
    """
    times = {} if times is None else times
    t = time.perf_counter()
    blocks = frozen(np.asarray(blocks, dtype=float))  # the four remembered calls digest the pool once
    with contextlib.ExitStack() as stack:
        if started is None:
            started = stack.enter_context(Started())
        start_bound(started, "bound", blocks, k, F0)
        picked = greedy(blocks, k, F0=F0, criterion=criterion, test_blocks=test_blocks)
        picked = exchange(blocks, picked, F0=F0, criterion=criterion, test_blocks=test_blocks)
        times["selection"] = time.perf_counter() - t
        t = time.perf_counter()
        bound = started.value("bound")
        times["bound"] = time.perf_counter() - t
    if criterion in ("D", "O1"):
        t = time.perf_counter()
        picked = round_relaxation(blocks, bound.weights, picked, F0=F0, seed=seed)
        times["selection"] += time.perf_counter() - t
    return picked, bound


def summarise_design(
    name: str, info: DesignInformation, idx: npt.ArrayLike, bound: Bound | None = None
) -> DesignSummary:
    """Score the design ``idx`` (rows of ``info``'s poses): log det, D-efficiency, stds, indices."""
    idx = np.asarray(idx, dtype=int)
    log_det = info.log_det(idx)
    eff = None
    if bound is not None and np.isfinite(log_det):
        eff = float(d_efficiency(log_det, bound, info.estimated.size))
    return DesignSummary(
        name, int(idx.size), log_det, eff, info.predicted_std(idx), info.observability(idx), idx
    )


def size_sweep(
    info: DesignInformation, F0: np.ndarray, criterion: str, test_blocks: np.ndarray | None, sweep: tuple[int, int]
) -> SizeSweep:
    lo, hi = sweep
    hi = min(hi, info.n_poses)
    nested = greedy(info.blocks, hi, F0=F0, criterion=criterion, test_blocks=test_blocks)
    sizes: list[int] = []
    log_det: list[float] = []
    stds: dict[str, list[float | None]] = {name: [] for name in info.names}
    for k in range(max(lo, 1), hi + 1):
        sizes.append(k)
        log_det.append(info.log_det(nested[:k]))
        for name, v in info.predicted_std(nested[:k]).items():
            stds[name].append(v)
    return SizeSweep(tuple(sizes), tuple(log_det), stds)
