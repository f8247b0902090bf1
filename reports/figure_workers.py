"""A report's figures drawn in forked worker processes (:mod:`optcal.forked_calls`): their PNGs, on every core.

Each figure of a report costs 0.1-0.5 s of CPU (ticks, text, the PNG) and needs
nothing of the others, far more than forking a process that already holds the
result it draws. A :class:`FigureBatch` takes the drawing calls as soon as their
inputs are known (the demo adds its plan's figures while it goes on scoring and
calibrating); the PNG bytes are those a call in this process draws.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TypeVar

from optcal.forked_calls import ForkedCalls, available_cores, call_named

__all__ = ["FigureBatch", "available_cores", "render_all", "render_named"]

K = TypeVar("K")
T = TypeVar("T")

FigureBatch = ForkedCalls
"""Drawing calls in forked workers (:class:`~optcal.forked_calls.ForkedCalls`)."""


def render_all(calls: Sequence[Callable[[], T]], workers: int | None = None) -> list[T]:
    """``[call() for call in calls]``, drawn as :func:`render_named` draws (in order)."""
    return list(render_named(dict(enumerate(calls)), workers).values())


def render_named(calls: Mapping[K, Callable[[], T]], workers: int | None = None) -> dict[K, T]:
    """``{name: call() for name, call in calls.items()}``, the calls shared between this process and forked
    workers, ``workers`` processes in all (default: one per available core); each value must pickle (bytes do).

    The figures of a report, each its own call: the processes share them one figure at a time, so a
    report of many figures keeps every core busy to its end (the demo's 14 between 2 processes).
    """
    return call_named(calls, available_cores() if workers is None else workers)
