"""Standard output into a pipe the reader closed (``optcal ... | head -1``): the rest is dropped, quietly.

A reader that stops early is not an error of the command: its files are
written (every command writes before it prints), so it ends with its own
exit code, no traceback and no "Broken pipe" line. Python ignores SIGPIPE
and raises :class:`BrokenPipeError` instead; inside :func:`closed_pipe_tolerated`
standard output swallows it, and its descriptor is pointed at the null
device so that the flush at exit cannot raise again.
"""

from __future__ import annotations

import errno
import os
import sys
from contextlib import contextmanager

__all__ = ["closed_pipe_tolerated"]


class _PipeOut:
    """A text stream over ``stream`` that drops everything once the reader has gone."""

    def __init__(self, stream):
        self._stream = stream
        self.closed_by_reader = False

    def _gone(self) -> None:
        self.closed_by_reader = True
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass

    def write(self, text: str) -> int:
        if self.closed_by_reader:
            return len(text)
        try:
            return self._stream.write(text)
        except OSError as err:
            if not isinstance(err, BrokenPipeError) and err.errno != errno.EPIPE:
                raise
            self._gone()
            return len(text)

    def flush(self) -> None:
        if self.closed_by_reader:
            return
        try:
            self._stream.flush()
        except OSError as err:
            if not isinstance(err, BrokenPipeError) and err.errno != errno.EPIPE:
                raise
            self._gone()

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextmanager
def closed_pipe_tolerated():
    """Run the block with standard output tolerant of a reader that closed the pipe."""
    real = sys.stdout
    proxy = _PipeOut(real)
    sys.stdout = proxy
    try:
        yield proxy
    finally:
        try:
            proxy.flush()
        finally:
            sys.stdout = real
