"""A report's figures drawn in forked worker processes (:mod:`optcal.forked_calls`): their PNGs, on every core.

Each figure of a report costs 0.1-0.5 s of CPU (ticks, text, the PNG) and needs
nothing of the others, far more than forking a process that already holds the
result it draws. A :class:`FigureBatch` takes the drawing calls as soon as their
inputs are known (the demo adds its plan's figures while it goes on scoring and
calibrating); the PNG bytes are those a call in this process draws.
"""

from __future__ import annotations

from optcal.forked_calls import ForkedCalls, available_cores, call_all, call_named

__all__ = ["FigureBatch", "available_cores", "render_all", "render_named"]

FigureBatch = ForkedCalls
"""Drawing calls in forked workers (:class:`~optcal.forked_calls.ForkedCalls`)."""

render_all = call_all
"""``[call() for call in calls]``, the figures shared between this process and forked workers
(:func:`~optcal.forked_calls.call_all`); each value must pickle (PNG bytes do)."""

render_named = call_named
"""``{name: call()}``, drawn one figure at a time by every process (:func:`~optcal.forked_calls.call_named`):
a report of many figures keeps every core busy to its end (the demo's 14 between 2 processes)."""
