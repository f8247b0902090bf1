"""``OPTCAL_CORES`` (optcal/forked_calls.py): the cores optcal's forked calls may use."""

from __future__ import annotations

import os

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
