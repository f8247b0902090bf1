"""``OPTCAL_CORES`` (optcal/forked_calls.py): the cores optcal's forked calls may use."""

from __future__ import annotations

import os
import time

import pytest

from optcal import forked_calls
from optcal.errors import ArgumentError


def test_optcal_cores_caps_the_available_cores_and_one_runs_every_call_here(monkeypatch):
    monkeypatch.delenv("OPTCAL_CORES", raising=False)
    every = forked_calls.available_cores()
    monkeypatch.setenv("OPTCAL_CORES", str(every + 3))
    assert forked_calls.available_cores() == every  # a cap, never more than the affinity gives
    monkeypatch.setenv("OPTCAL_CORES", " 1 ")
    assert forked_calls.available_cores() == 1
    assert forked_calls.call_all([os.getpid, os.getpid]) == [os.getpid()] * 2  # no worker forked


@pytest.mark.parametrize("value", ["0", "-2", "two", "1.5"])
def test_a_bad_optcal_cores_names_the_variable_and_the_rule(monkeypatch, value):
    monkeypatch.setenv("OPTCAL_CORES", value)
    with pytest.raises(ArgumentError, match=r"OPTCAL_CORES must be a whole number >= 1"):
        forked_calls.available_cores()


def test_will_fork_says_whether_a_batch_forks(monkeypatch):
    monkeypatch.setattr(forked_calls, "available_cores", lambda: 1)
    assert not forked_calls.will_fork() and not forked_calls.will_fork(1)
    monkeypatch.setattr(forked_calls, "available_cores", lambda: 2)
    assert forked_calls.will_fork() == forked_calls.will_fork(2) == forked_calls._forkable()
    if forked_calls._forkable():  # inside a call (a worker, or this process running calls) nothing forks again
        assert forked_calls.call_all([forked_calls.will_fork] * 2, workers=2) == [False, False]


class _Odd(Exception):
    """Pickles, but cannot be rebuilt from its args (its __init__ takes two)."""

    def __init__(self, a, b):
        super().__init__(a)


def test_an_error_that_cannot_be_rebuilt_arrives_as_text(monkeypatch):
    if not forked_calls._forkable():
        pytest.skip("no fork here")
    monkeypatch.setattr(forked_calls, "available_cores", lambda: 2)
    parent = os.getpid()

    def call():
        if os.getpid() != parent:
            raise _Odd("from the worker", 2)
        time.sleep(0.3)  # the worker takes the other call meanwhile
        return parent

    with pytest.raises(RuntimeError, match="a forked worker failed: _Odd: from the worker"):
        forked_calls.call_all([call, call], workers=2)
