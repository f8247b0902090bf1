"""Randomised rounding of the D relaxation: never worse, reaches brute force, order-free, checked inputs."""

import itertools

import numpy as np
import pytest

from optcal.planners.design.design_bound import d_optimal_bound
from optcal.planners.design.design_criteria import information_matrix
from optcal.planners.design.fedorov_exchange import exchange
from optcal.planners.design.greedy_design import greedy, random_design
from optcal.planners.design.relaxation_rounding import round_relaxation


def synthetic_pool(n: int, seed: int, r: int = 6, m: int = 12) -> np.ndarray:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, r, m)) * np.geomspace(0.05, 5.0, m)
    A[::5, 3:] = 0.0
    return A


def logdet(A, design) -> float:
    return float(np.linalg.slogdet(information_matrix(A, design))[1])


@pytest.fixture(scope="module")
def pool():
    A = synthetic_pool(300, seed=4)
    return A, d_optimal_bound(A, 20, method="frank-wolfe")


def test_rounding_never_scores_below_the_incumbent_nor_above_the_bound(pool):
    A, bound = pool
    for seed in range(3):
        start = random_design(len(A), 20, seed)
        incumbent = exchange(A, start)
        out = round_relaxation(A, bound.weights, incumbent, seed=seed)
        assert len(set(out.tolist())) == 20
        assert logdet(A, out) >= logdet(A, incumbent) - 1e-12
        assert logdet(A, out) <= bound.logdet_upper
    # a poor incumbent (random) is always improved, to at least greedy + exchange's level here
    weak = random_design(len(A), 20, 7)
    out = round_relaxation(A, bound.weights, weak)
    assert logdet(A, out) > logdet(A, weak) + 1.0
    assert logdet(A, out) >= logdet(A, exchange(A, greedy(A, 20))) - 1e-6


def test_rounding_finds_the_brute_force_optimum_of_a_small_pool():
    A = synthetic_pool(16, seed=5, m=8)
    k = 4
    best = max(itertools.combinations(range(16), k), key=lambda S: logdet(A, list(S)))
    bound = d_optimal_bound(A, k, method="conic")
    out = round_relaxation(A, bound.weights, random_design(16, k, 0), rounds=16)
    assert sorted(out.tolist()) == sorted(best)


def test_rounding_does_not_depend_on_the_pool_order(pool):
    A, bound = pool
    perm = np.random.default_rng(11).permutation(len(A))
    inv = np.argsort(perm)
    incumbent = random_design(len(A), 20, 3)
    a = round_relaxation(A, bound.weights, incumbent, seed=2)
    b = perm[round_relaxation(A[perm], bound.weights[perm], inv[incumbent], seed=2)]
    assert sorted(a.tolist()) == sorted(b.tolist())


def test_rounding_inputs_are_checked(pool):
    A, bound = pool
    with pytest.raises(ValueError, match=r"weights must be a finite array of shape \(300,\)"):
        round_relaxation(A, bound.weights[:10], np.arange(20))
    with pytest.raises(ValueError, match="rounds"):
        round_relaxation(A, bound.weights, np.arange(20), rounds=-1)
    assert round_relaxation(A, bound.weights, np.arange(20), rounds=0).tolist() == list(range(20))
