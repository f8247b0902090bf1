"""Designs stored on disk across processes (planners/design/design_store.py, issue 28): read back
bit for bit, keyed by every input and the code, never for a timed call, off on request."""

from __future__ import annotations

import numpy as np
import pytest

from optcal.planners.design import design_memo, design_store, greedy_design
from optcal.planners.design.design_bound import d_optimal_bound
from optcal.planners.design.greedy_design import greedy


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setenv("OPTCAL_CACHE", "on")
    monkeypatch.setenv("OPTCAL_CACHE_DIR", str(tmp_path / "designs"))
    return tmp_path / "designs"


@pytest.fixture
def blocks():
    return np.random.default_rng(0).normal(size=(400, 6, 8))


def _counted(monkeypatch):
    calls = []
    picks = greedy_design._picks
    monkeypatch.setattr(greedy_design, "_picks", lambda *a: calls.append(1) or picks(*a))
    return calls


def test_a_stored_design_is_read_back_bit_for_bit_by_a_fresh_memo(store, blocks, monkeypatch):
    calls = _counted(monkeypatch)
    first = greedy(blocks, 12)
    assert len(list(store.glob("*.npz"))) == 1
    design_memo.clear()  # as a new process: only the disk remembers
    again = greedy(blocks.copy(), 12)
    assert calls == [1]
    np.testing.assert_array_equal(again, first)
    assert again.dtype == first.dtype
    greedy(blocks, 13)  # another input: another entry, computed
    assert calls == [1, 1] and len(list(store.glob("*.npz"))) == 2


def test_a_bound_comes_back_whole_and_read_only(store, blocks):
    bound = d_optimal_bound(blocks, 12, method="frank-wolfe")
    design_memo.clear()
    again = d_optimal_bound(blocks, 12, method="frank-wolfe")
    assert again is not bound
    for field in ("logdet_upper", "kind", "relaxed_logdet", "gap", "status", "solver", "seconds"):
        assert getattr(again, field) == getattr(bound, field), field
    np.testing.assert_array_equal(again.weights, bound.weights)
    assert not again.weights.flags.writeable


def test_other_code_a_corrupt_file_or_a_timed_call_compute_anew(store, blocks, monkeypatch):
    calls = _counted(monkeypatch)
    greedy(blocks, 12)
    design_memo.clear()
    monkeypatch.setattr(design_store, "code_version", lambda: "another version of the code")
    greedy(blocks, 12)
    assert calls == [1, 1]
    for path in store.glob("*.npz"):
        path.write_bytes(b"not a design")
    design_memo.clear()
    np.testing.assert_array_equal(greedy(blocks, 12), greedy_design.greedy.__wrapped__(blocks, 12))
    assert len(calls) == 4  # the corrupt entry computed again (and the reference)
    before = set(store.glob("*.npz"))
    d_optimal_bound(blocks, 12, method="frank-wolfe", time_limit_s=30.0)  # depends on the load: not stored
    assert set(store.glob("*.npz")) == before


def test_only_the_newest_are_kept(store, blocks, monkeypatch):
    monkeypatch.setattr(design_store, "MAX_FILES", 2)
    for k in (10, 11, 12):
        greedy(blocks, k)
    assert len(list(store.glob("*.npz"))) == 2


def test_off_stores_nothing(store, blocks, monkeypatch):
    monkeypatch.setenv("OPTCAL_CACHE", "off")
    greedy(blocks, 12)
    assert not store.exists()
    assert not design_store.enabled()


def test_the_key_covers_the_design_code(tmp_path):
    import shutil
    from pathlib import Path

    shutil.copytree(Path(design_store.__file__).parent, tmp_path / "design")
    before = design_store.source_digest(tmp_path / "design")
    assert before == design_store.code_version()  # the copy is the code
    source = tmp_path / "design" / "fedorov_exchange.py"
    source.write_text(source.read_text() + "\n# one more line\n")
    assert design_store.source_digest(tmp_path / "design") != before


def test_the_key_covers_the_blas_kernel_and_its_threads(tmp_path, monkeypatch):
    import shutil
    from pathlib import Path

    import threadpoolctl

    shutil.copytree(Path(design_store.__file__).parent, tmp_path / "design")
    with threadpoolctl.threadpool_limits(1, user_api="blas"):
        one = design_store.blas_kernels()
        before = design_store.source_digest(tmp_path / "design")
    assert one and all(k.startswith("blas ") and k.endswith(" threads 1") for k in one)
    with threadpoolctl.threadpool_limits(2, user_api="blas"):  # two threads where the library allows two
        if design_store.blas_kernels() != one:
            assert design_store.source_digest(tmp_path / "design") != before
    monkeypatch.setattr(design_store, "blas_kernels", lambda: ["blas openblas SkylakeX threads 1"])
    assert design_store.source_digest(tmp_path / "design") != before


def test_a_started_call_stored_on_disk_is_read_here_without_a_worker(store, monkeypatch):
    from optcal import forked_calls

    monkeypatch.setattr(forked_calls, "available_cores", lambda: 2)
    A = np.random.default_rng(1).normal(size=(2100, 3, 8))  # Frank-Wolfe: a worker would be forked for it
    F0 = np.eye(8) * 1e-3
    first = d_optimal_bound(A, 6, F0=F0)
    design_memo.clear()  # as a new process: only the disk remembers
    forks = []
    monkeypatch.setattr(forked_calls.ForkedCalls, "add", lambda self, calls: forks.append(list(calls)))
    with design_memo.Started({"bound": (d_optimal_bound, (A, 6), {"F0": F0})}) as started:
        started.add({"new": (d_optimal_bound, (A, 7), {"F0": F0})})  # not stored: started in a worker
        assert forks == [["new"]]
        assert started._batch is not None
        started._batch.results = lambda: {"new": d_optimal_bound.__wrapped__(A, 7, F0=F0)}
        again = started.value("bound")
    assert again.to_json() == first.to_json() and np.array_equal(again.weights, first.weights)
    assert not again.weights.flags.writeable and d_optimal_bound(A, 6, F0=F0) is again  # remembered here
