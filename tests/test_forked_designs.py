"""The selection's independent computation on another core (issue 28): the certified bound while greedy
and exchange run (design_memo.Started), bit for bit what one core computes and remembered here as if
computed here, a conic bound never in a forked worker; and the score that plans no comparison design
unless asked (compare_plan)."""

from __future__ import annotations

import numpy as np
import pytest

from optcal import forked_calls
from optcal.errors import ArgumentError
from optcal.files.measurement_file import read_poses
from optcal.files.setup_file import read_setup_file
from optcal.planners.design import design_bound, design_memo
from optcal.planners.design.design_bound import d_optimal_bound
from optcal.planners.plan import plan_design
from optcal.planners.plan.plan_design import optimised_design
from optcal.planners.pool.feasible_pool import feasible_pool
from optcal.planners.scoring.dataset_score import score_dataset
from tests.helpers import EXAMPLE


def _pool(n: int, seed: int, r: int = 3, m: int = 8) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, r, m)) * np.geomspace(0.1, 3.0, m), np.diag(np.geomspace(1e-3, 1e-1, m))


def _cores(monkeypatch, n: int) -> None:
    monkeypatch.setattr(forked_calls, "available_cores", lambda: n)


def _fw_here(monkeypatch) -> list[int]:
    """The design sizes k of the Frank-Wolfe runs made in this process (a forked worker's are its own)."""
    seen: list[int] = []
    plain = design_bound.frank_wolfe

    def counted(A, F0, k, *args, **kwargs):
        seen.append(k)
        return plain(A, F0, k, *args, **kwargs)

    monkeypatch.setattr(design_bound, "frank_wolfe", counted)
    return seen


def test_the_bound_from_another_core_is_the_one_computed_here_and_is_remembered_here(monkeypatch):
    A, F0 = _pool(2100, seed=1)  # above 2000 candidates: Frank-Wolfe (no cvxpy)
    runs = {}
    for cores in (1, 2):
        _cores(monkeypatch, cores)
        seen = _fw_here(monkeypatch)
        design_memo.clear()
        picked, bound = optimised_design(A, 12, F0, seed=3)
        assert len(seen) == (1 if cores == 1 else 0)  # on two cores the bound was computed in a worker
        again = d_optimal_bound(A.copy(), 12, F0=F0)  # the same call: remembered here, not computed again
        assert again is bound and len(seen) == (1 if cores == 1 else 0)
        assert not bound.weights.flags.writeable  # as a computed Bound's (it came back pickled)
        runs[cores] = picked, bound
    (p1, b1), (p2, b2) = runs[1], runs[2]
    np.testing.assert_array_equal(p2, p1)
    np.testing.assert_array_equal(b2.weights, b1.weights)
    assert b2.to_json() == b1.to_json() and b2.logdet_upper == b1.logdet_upper


def test_started_runs_remembered_calls_only_and_takes_values_after_every_start(monkeypatch):
    A, F0 = _pool(2100, seed=2)
    _cores(monkeypatch, 2)
    design_memo.clear()
    with pytest.raises(ArgumentError, match="not a remembered"):
        design_memo.Started({"plain": (np.sum, (A,), {})})
    known = d_optimal_bound(A, 5, F0=F0)
    seen = _fw_here(monkeypatch)
    with design_memo.Started({"known": (d_optimal_bound, (A, 5), {"F0": F0})}) as started:
        started.add({"new": (d_optimal_bound, (A, 6), {"F0": F0})})
        assert started.value("known") is known and 5 not in seen  # remembered: not computed again
        assert started.value("new").to_json() == d_optimal_bound.__wrapped__(A, 6, F0=F0).to_json()
        with pytest.raises(RuntimeError, match="before taking a value"):
            started.add({"late": (d_optimal_bound, (A, 7), {"F0": F0})})
        with pytest.raises(ArgumentError, match="was not started"):
            started.value("other")


def test_a_conic_bound_is_computed_here_never_in_a_forked_worker(monkeypatch):
    # Clarabel's thread pool does not survive a fork: a child of a process that solved a conic bound hangs
    assert not design_bound.solved_by_frank_wolfe(2000) and design_bound.solved_by_frank_wolfe(2001)
    assert design_bound.solved_by_frank_wolfe(10, method="frank-wolfe")
    assert not design_bound.solved_by_frank_wolfe(10**6, method="conic")
    A, F0 = _pool(2100, seed=3)
    _cores(monkeypatch, 2)
    design_memo.clear()
    seen = _fw_here(monkeypatch)
    with design_memo.Started() as started:
        started.add({"here": (d_optimal_bound, (A, 4), {"F0": F0})}, in_process=True)
        assert seen == []  # named only: computed when asked for, here
        bound = started.value("here")
    assert seen == [4] and d_optimal_bound(A, 4, F0=F0) is bound  # and remembered


@pytest.fixture(scope="module")
def scored():
    """The example setup and 20 poses of its plan, the memo cleared (the pool of 5000 candidates has 2412
    feasible: the Frank-Wolfe bound, no cvxpy)."""
    setup = read_setup_file(EXAMPLE)
    poses = read_poses(EXAMPLE.parent / "plan.csv", setup.chain.joint_names).subset(np.arange(20))
    design_memo.clear()
    return setup, poses


def test_the_score_plans_no_comparison_design_unless_asked(scored, monkeypatch):
    setup, poses = scored

    def refused(*args, **kwargs):
        raise AssertionError("the score planned a comparison design it was not asked for")

    for name in ("greedy", "exchange", "round_relaxation"):
        monkeypatch.setattr(plan_design, name, refused)
    eff = score_dataset(setup, poses, pool_size=5000).efficiency
    assert eff.vs_optimised_plan is None and eff.optimised_plan_vs_bound is None and eff.vs_bound > 0.9
    assert "--compare-plan" in eff.to_json()["note"]
    with pytest.raises(ArgumentError, match="compare_plan"):
        score_dataset(setup, poses, pool_size=5000, compare_plan="yes")


def test_the_score_compared_with_a_plan_gives_the_figures_of_an_optimised_design(scored):
    setup, poses = scored
    bare = score_dataset(setup, poses, pool_size=5000).efficiency
    full = score_dataset(setup, poses, pool_size=5000, compare_plan=True)
    eff = full.efficiency
    assert eff.vs_bound == bare.vs_bound  # the same bound, bit for bit
    # the figures an optimised plan of the same size gives (before: always computed so)
    info = full.information
    pool_info = info.evaluated(q_rad=feasible_pool(setup, 5000, 0).q_rad, x=info.problem.zero())
    best, bound = optimised_design(pool_info.blocks, poses.n_poses, info.F0)
    m = info.estimated.size
    ld, ld_best = info.log_det(), pool_info.log_det(best)
    assert eff.vs_optimised_plan == float(np.exp((ld - ld_best) / m))
    assert eff.optimised_plan_vs_bound == design_bound.d_efficiency(ld_best, bound, m)
    assert eff.vs_optimised_plan >= eff.vs_bound and eff.optimised_plan_vs_bound <= 1.0
    assert "--compare-plan" not in full.to_json()["d_efficiency"]["note"]
