"""Figures drawn in forked workers (reports/figure_workers.py): the values of the calls, in order, the
PNGs byte for byte those drawn here, an error raised as here, a nested call run in its worker."""

from __future__ import annotations

import os

import pytest

from optcal.reports import figures
from optcal.reports.figure_workers import render_all, render_named
from optcal.reports.html_page import figure_png


def _pid_and(value):
    return os.getpid(), value


def test_the_calls_run_in_other_processes_and_come_back_in_order():
    out = render_all([lambda v=v: _pid_and(v) for v in range(5)], workers=2)
    assert [v for _, v in out] == list(range(5))
    assert os.getpid() not in {pid for pid, _ in out}
    # one worker, or a call inside a worker: run here, in order
    assert render_all([lambda v=v: _pid_and(v) for v in range(3)], workers=1) == [(os.getpid(), v) for v in range(3)]
    nested = render_all([lambda: render_all([lambda: os.getpid(), lambda: os.getpid()]) for _ in range(2)], workers=2)
    assert all(len(set(pids)) == 1 for pids in nested)


def test_named_calls_come_back_under_their_names_in_their_order():
    names = ["c", "a", ("plan", "b"), "d"]
    out = render_named({name: (lambda name=name: (name, os.getpid())) for name in names}, workers=2)
    assert list(out) == names
    assert all(out[name][0] == name for name in names)
    assert os.getpid() not in {pid for _, pid in out.values()}
    assert render_named({}) == {}


def test_an_error_in_a_worker_is_raised_here():
    def fails():
        raise ValueError("drawing failed")

    with pytest.raises(ValueError, match="drawing failed"):
        render_all([lambda: 1, fails], workers=2)


def test_a_figure_drawn_in_a_worker_is_the_figure_drawn_here():
    import optcal

    result = optcal.calibrate("examples/setup.toml", "examples/measurements.csv").result
    calls = [lambda: figure_png(figures.residual_histograms(result)), lambda: figure_png(figures.correlation_heatmap(result))]
    assert render_all(calls, workers=2) == [call() for call in calls]
