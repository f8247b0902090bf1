"""Progress of long steps on stderr, through one mechanism, silent when stderr is not a terminal.

A job's ``progress(step, done, total)`` callback names the step it is in
(``"candidate pool: feasibility"``, ``"selection and bound"``, ...). The line
is redrawn in place on a terminal and ends when the step ends; it is silent
when stderr is not a terminal, unless asked (``--progress``).
"""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """A ``progress(step, done, total)`` callback writing one line per step to ``stream``.

    Args:
        label: the command (``"plan"``), printed before the step.
        enabled: None = only when ``stream`` is a terminal.
        stream: default ``sys.stderr``.
    """

    def __init__(self, label: str, enabled: bool | None = None, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.is_tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = self.is_tty if enabled is None else enabled
        self.label = label
        self._step: str | None = None
        self._t0 = 0.0
        self._last = 0.0

    def __call__(self, step: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if step != self._step:
            self._step, self._t0, self._last = step, now, 0.0
        elif done < total and now - self._last < 0.1:
            return  # at most 10 redraws a second
        self._last = now
        if not self.is_tty:  # a log, not a screen: one line per finished step
            if done >= total:
                print(f"{self.label}: {step}: done ({now - self._t0:.1f} s)", file=self.stream, flush=True)
            return
        pct = 100 * done // max(total, 1)
        text = f"\r{self.label}: {step}: {pct}% ({now - self._t0:.1f} s)"
        end = "\n" if done >= total else ""
        print(text, end=end, file=self.stream, flush=True)
