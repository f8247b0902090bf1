"""Designs remembered within a process (planners/design/design_memo.py): a repeated call returns the
stored value (a copy), any change of an argument's content or of the setup object computes anew."""

from __future__ import annotations

import numpy as np

from optcal.planners.design import design_memo
from optcal.planners.design.greedy_design import greedy
from tests.helpers import leg_setup


def test_a_call_is_remembered_by_the_content_of_its_arguments():
    calls = []

    @design_memo.remembered
    def twice(a, k=1):
        calls.append(k)
        return 2 * a * k

    design_memo.clear()
    a = np.arange(6.0)
    first = twice(a, k=3)
    again = twice(a.copy(), k=3)  # another array, the same content
    np.testing.assert_array_equal(again, first)
    assert calls == [3]
    again[0] = 99.0  # a copy: what is stored is not changed
    np.testing.assert_array_equal(twice(a, k=3), 6 * a)
    b = a.copy()
    b[2] = np.nextafter(b[2], 10.0)  # one bit
    twice(b, k=3)
    twice(a, k=4)
    twice(a.astype(np.float32), k=3)
    assert calls == [3, 3, 4, 3]


def test_a_setup_call_is_remembered_per_setup_object_and_the_ignored_arguments_left_out():
    calls = []

    @design_memo.remembered_per_setup("progress")
    def pool(setup, size, progress=None):
        calls.append(size)
        return np.full(size, float(len(calls)))

    design_memo.clear()
    s1, s2 = leg_setup(), leg_setup()
    pool(s1, 3, progress=print)
    pool(s1, 3, progress=None)
    pool(s2, 3)  # an equal setup, another object: computed again
    pool(s1, 4)
    assert calls == [3, 3, 4]


def test_the_planners_greedy_is_the_same_remembered_or_not():
    rng = np.random.default_rng(0)
    blocks = rng.normal(size=(300, 6, 8))
    design_memo.clear()
    first = greedy(blocks, 12)
    np.testing.assert_array_equal(greedy(blocks, 12), first)
    np.testing.assert_array_equal(greedy.__wrapped__(blocks, 12), first)


def test_a_frozen_array_is_digested_once_and_a_writeable_one_at_every_call(monkeypatch):
    calls = []

    @design_memo.remembered
    def total(a):
        calls.append(1)
        return float(a.sum())

    design_memo.clear()
    a = np.arange(12.0).reshape(3, 4)
    hashed = []
    real = design_memo.hashlib.blake2b

    def counted(*args, **kwargs):
        hashed.append(args[0] if args else b"")
        return real(*args, **kwargs)

    monkeypatch.setattr(design_memo.hashlib, "blake2b", counted)
    still = design_memo.frozen(a)
    assert not still.flags.writeable and still.base is None
    assert total(still) == total(a) == total(still) == 66.0  # one key: the content's
    assert calls == [1]
    arrays = [h for h in hashed if h.startswith(b"array")]
    assert len(arrays) == 2  # the frozen copy once, the writeable original once
    a[0, 0] = 100.0  # a writeable array is digested again at every call: its change is seen
    assert total(a) == 166.0 and calls == [1, 1]


def test_a_frozen_array_frozen_again_is_itself_not_another_copy(monkeypatch):
    a = np.arange(24.0).reshape(2, 3, 4)
    once = design_memo.frozen(a)
    digested = []
    monkeypatch.setattr(design_memo, "_content_digest", lambda x: digested.append(1) or b"")
    assert design_memo.frozen(once) is once and digested == []  # neither copied nor digested again
    view = once[:]  # read-only too, but not the array frozen() made: a copy of its own
    again = design_memo.frozen(view)
    assert again is not view and again is not once and digested == [1]
    b = np.arange(24.0).reshape(2, 3, 4)  # writeable: always copied
    assert design_memo.frozen(b) is not b


def test_sorted_distinct_is_numpys_unique_without_numpy_ma():
    import subprocess
    import sys

    from optcal.planners.design.design_arguments import sorted_distinct

    rng = np.random.default_rng(0)
    for a in (np.zeros(0, int), np.array([5]), rng.integers(-3, 4, 50), rng.integers(0, 10**6, 1000), rng.normal(size=20)):
        want = np.unique(a)
        got = sorted_distinct(a)
        assert got.dtype == want.dtype and np.array_equal(got, want)
    code = ("import sys, numpy as np; from optcal.planners.design.design_arguments import sorted_distinct, as_indices;"
            "sorted_distinct(np.array([3, 1, 3])); as_indices([2, 0, 1], 3, 'x'); print('numpy.ma' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
