"""The roundings' exchanges run in lockstep (issue 28): each row takes exactly the swaps of
:func:`exchange` from its start, singular starts and lone informers included."""

import numpy as np
import pytest

from optcal.planners.design.design_criteria import information_matrix
from optcal.planners.design.fedorov_exchange import exchange
from optcal.planners.design.lockstep_exchange import exchange_each
from optcal.planners.design.swap_ratios import SwapScorer


def _pool(n: int, seed: int, r: int = 6, m: int = 12) -> np.ndarray:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, r, m)) * np.geomspace(0.05, 5.0, m)
    A[::5, 3:] = 0.0
    return A


def _starts(rng, allowed, k, rows):
    return np.array([rng.choice(allowed, size=k, replace=False) for _ in range(rows)])


@pytest.mark.parametrize("prior", [True, False])  # without a prior, singular starts take the ridge
def test_each_row_is_the_exchange_of_its_start(prior):
    A = _pool(240, seed=3)
    m = A.shape[2]
    F0 = np.diag(np.geomspace(1e-3, 1.0, m)) if prior else np.zeros((m, m))
    rng = np.random.default_rng(1)
    allowed = rng.permutation(240)[:90]  # a subset, in no particular order
    for k in (2, 8, 15):  # 2 poses (12 rows) cannot determine 12 parameters without the prior
        starts = _starts(rng, allowed, k, 6)
        out = exchange_each(A, starts, F0, allowed)
        for start, row in zip(starts, out, strict=True):
            np.testing.assert_array_equal(row, exchange(A, start, F0, candidate_subset=allowed))
        assert np.all(np.isin(out, allowed))
        assert all(len(set(row.tolist())) == k for row in out)
        changed = (out != starts).any(axis=1)
        assert changed.any()  # the test would not see a lockstep that never swaps
        for start, row in zip(starts, out, strict=True):  # never worse than the start
            assert np.linalg.slogdet(F0 + information_matrix(A, row))[1] >= np.linalg.slogdet(
                F0 + information_matrix(A, start)
            )[1] - 1e-12


def test_a_pose_alone_informing_a_direction_takes_the_scorers_form(monkeypatch):
    A = _pool(120, seed=8, m=8)
    A[:, :, -1] = 0.0
    A[[5, 17, 60], :, -1] = np.random.default_rng(2).standard_normal((3, 6))  # three informers of the last column
    m = A.shape[2]
    F0 = 1e-6 * np.eye(m)
    allowed = np.arange(120)
    rng = np.random.default_rng(4)
    starts = np.array([np.r_[5, rng.choice(np.setdiff1d(allowed, [5, 17, 60]), 9, replace=False)] for _ in range(4)])
    calls = []
    best = SwapScorer.best
    monkeypatch.setattr(SwapScorer, "best", lambda self, *a: calls.append(a) or best(self, *a))
    out = exchange_each(A, starts, F0, allowed)
    assert calls  # the lone informer (pose 5) was scored by the scorer's form
    monkeypatch.setattr(SwapScorer, "best", best)
    for start, row in zip(starts, out, strict=True):
        np.testing.assert_array_equal(row, exchange(A, start, F0, candidate_subset=allowed))


def test_no_rows_and_no_sweeps():
    A = _pool(30, seed=1)
    F0 = np.eye(A.shape[2])
    assert exchange_each(A, np.zeros((0, 4), dtype=np.intp), F0, np.arange(30)).shape == (0, 4)
    starts = np.array([[0, 1, 2, 3]])
    np.testing.assert_array_equal(exchange_each(A, starts, F0, np.arange(30), max_sweeps=0), starts)
