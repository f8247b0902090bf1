"""Figures drawn in forked workers (optcal/forked_calls.py, reports/figure_workers.py): the values of the calls, in order, drawn here
and in a worker at once, in the background before they are collected, the PNGs byte for byte those drawn
here, an error raised as here, a nested call run in its process, a batch given up stopped."""

from __future__ import annotations

import os
import time

import pytest

from optcal.reports import figures
from optcal.reports.figure_workers import FigureBatch, render_all, render_named
from optcal.reports.html_page import figure_png


def _pid_and(value):
    return os.getpid(), value


def _mark(path, text: str = "") -> None:
    """``path`` with ``text``, whole when it appears (written aside, then renamed)."""
    aside = path.with_name(path.name + ".part")
    aside.write_text(text)
    aside.rename(path)


def _wait_for(path, seconds: float = 20.0) -> None:
    deadline = time.monotonic() + seconds
    while not path.exists():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{path.name} never appeared")
        time.sleep(0.005)


def test_the_calls_are_drawn_here_and_in_a_worker_at_once_and_come_back_in_order(tmp_path):
    flag = tmp_path / "second"

    def first():  # ends only once another process has drawn the second call
        _wait_for(flag)
        return _pid_and(0)

    def second():
        flag.touch()
        return _pid_and(1)

    out = render_all([first, second, *(lambda v=v: _pid_and(v) for v in range(2, 5))], workers=2)
    assert [v for _, v in out] == list(range(5))
    assert out[0][0] != out[1][0] and os.getpid() in {out[0][0], out[1][0]}  # this process and one worker
    # one worker, or a call inside a drawing call: run here, in order
    assert render_all([lambda v=v: _pid_and(v) for v in range(3)], workers=1) == [(os.getpid(), v) for v in range(3)]
    nested = render_all([lambda: render_all([lambda: os.getpid(), lambda: os.getpid()]) for _ in range(2)], workers=2)
    assert all(len(set(pids)) == 1 for pids in nested)


def test_a_batch_is_drawn_in_the_background_before_it_is_collected(tmp_path):
    def drawn(name):
        (tmp_path / name).touch()
        return name, os.getpid()

    with FigureBatch(workers=2) as batch:
        batch.add({("plan", n): (lambda n=n: drawn(f"plan {n}")) for n in "abc"})
        for n in "abc":
            _wait_for(tmp_path / f"plan {n}")  # drawn while this process does other work
        batch.add({("score", n): (lambda n=n: drawn(f"score {n}")) for n in "xy"})  # a newer worker knows these
        for n in "xy":
            _wait_for(tmp_path / f"score {n}")

        def first():  # the calibration's: one drawn here, one by the newest worker, the first waiting for the second
            _wait_for(tmp_path / "calibration second")
            return drawn("calibration first")

        batch.add({("calibration", "first"): first, ("calibration", "second"): lambda: drawn("calibration second")})
        out = batch.results()  # what this process drew first, in its place among the others
    assert list(out) == [("plan", "a"), ("plan", "b"), ("plan", "c"), ("score", "x"), ("score", "y"),
                         ("calibration", "first"), ("calibration", "second")]
    assert [name for name, _ in out.values()] == ["plan a", "plan b", "plan c", "score x", "score y",
                                                  "calibration first", "calibration second"]
    pids = [pid for _, pid in out.values()]
    assert os.getpid() not in pids[:5] and os.getpid() in pids[5:] and len(set(pids[5:])) == 2


def test_named_calls_come_back_under_their_names_in_their_order():
    names = ["c", "a", ("plan", "b"), "d"]
    out = render_named({name: (lambda name=name: (name, os.getpid())) for name in names}, workers=2)
    assert list(out) == names
    assert all(out[name][0] == name for name in names)
    assert render_named({}) == {}


def test_an_error_in_a_worker_is_raised_here(tmp_path):
    def fails():
        raise ValueError("drawing failed")

    with pytest.raises(ValueError, match="drawing failed"):
        render_all([lambda: 1, fails], workers=2)
    with pytest.raises(ValueError, match="drawing failed"), FigureBatch(workers=2) as batch:
        batch.add({"fails": fails})
        time.sleep(0.05)
        batch.results()


def test_a_batch_given_up_stops_its_workers(tmp_path):
    pid_file = tmp_path / "pid"

    def endless():
        _mark(pid_file, str(os.getpid()))
        time.sleep(60)

    batch = FigureBatch(workers=2)
    batch.add({"endless": endless})
    _wait_for(pid_file)
    pid = int(pid_file.read_text())
    assert pid != os.getpid()
    batch.close()
    with pytest.raises(ProcessLookupError):  # stopped and reaped
        os.kill(pid, 0)


def test_a_figure_drawn_in_a_worker_is_the_figure_drawn_here(tmp_path):
    import optcal

    result = optcal.calibrate("examples/setup.toml", "examples/measurements.csv").result
    calls = {"histograms": lambda: figure_png(figures.residual_histograms(result)),
             "correlation": lambda: figure_png(figures.correlation_heatmap(result))}

    def in_worker(name):
        png = calls[name]()
        _mark(tmp_path / name, str(os.getpid()))
        return png

    with FigureBatch(workers=2) as batch:
        batch.add({name: (lambda name=name: in_worker(name)) for name in calls})
        for name in calls:
            _wait_for(tmp_path / name)
            assert int((tmp_path / name).read_text()) != os.getpid()
        drawn = batch.results()
    assert drawn == {name: call() for name, call in calls.items()}
