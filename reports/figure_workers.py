"""Figures drawn in forked worker processes: a report's independent figures, their PNGs, on every core.

Each figure of a report costs 0.2-0.6 s of CPU (layout, text, the PNG) and needs
nothing of the others, far more than forking a process that already holds the
result it draws. :func:`render_all` runs the drawing calls in up to one forked
child per available core and returns their values in order (the PNG bytes are the
same as a call in this process draws: the same code on the same data). It runs them
here instead where forking is not available (Windows, macOS' default), on one core,
for a single call, or inside a worker itself.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Mapping, Sequence
from typing import TypeVar, cast

__all__ = ["available_cores", "render_all", "render_named"]

K = TypeVar("K")
T = TypeVar("T")

# the calls of the running render_all, inherited by its forked children (never pickled: closures
# over the result are fine); None between calls
_CALLS: Sequence[Callable[[], object]] | None = None


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def _call(i: int) -> object:
    if _CALLS is None:  # set by render_all before the fork
        raise RuntimeError("figure worker started outside render_all")
    return _CALLS[i]()


def render_all(calls: Sequence[Callable[[], T]], workers: int | None = None) -> list[T]:
    """``[call() for call in calls]``, the calls shared among ``workers`` forked children
    (default: one per available core, at most one per call); each value must pickle (bytes do)."""
    global _CALLS
    n = len(calls)
    workers = min(n, available_cores()) if workers is None else min(n, workers)
    forkable = "fork" in multiprocessing.get_all_start_methods() and not multiprocessing.current_process().daemon
    if workers <= 1 or not forkable or _CALLS is not None:
        return [call() for call in calls]
    _CALLS = calls
    try:
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            return cast(list[T], pool.map(_call, range(n), chunksize=1))
    finally:
        _CALLS = None


def render_named(calls: Mapping[K, Callable[[], T]], workers: int | None = None) -> dict[K, T]:
    """``{name: call() for name, call in calls.items()}``, drawn as :func:`render_all` draws (in order).

    The figures of a report, each its own call: the workers share them one figure at a time, so a
    report of many figures keeps every core busy to its end (the demo's 14 among 2 workers).
    """
    return dict(zip(calls, render_all(list(calls.values()), workers), strict=True))
