"""How a message names an option: the library argument a Python caller passes, or the flag a command-line user types.

The core and the planner give advice in their messages ("use method='lm'"); a
Python caller should read the argument it can pass, a command-line user the flag
it can type ("use --method lm"). :func:`option` writes the first, or, inside
:func:`worded_as_flags` (the command line wraps every command in it, with its map
of arguments to flags), the second. One rule, one text, worded for its reader.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar

__all__ = ["option", "worded_as_flags"]

_FLAGS: ContextVar[Mapping[str, str] | None] = ContextVar("optcal_option_flags", default=None)
_UNSET = object()


def option(argument: str, value: object = _UNSET) -> str:
    """``argument`` (with ``value``: ``argument=value``, the value as Python writes it), or its flag
    (``--flag value``; a boolean value: the flag that sets it, e.g. ``session=False`` is
    ``--no-session``) inside :func:`worded_as_flags`; an argument without a flag keeps its name."""
    python = argument if value is _UNSET else f"{argument}={value!r}"
    flags = _FLAGS.get()
    if flags is None:
        return python
    if python in flags:  # a switch: the whole assignment has its flag
        return flags[python]
    flag = flags.get(argument)
    if flag is None:
        return python
    return flag if value is _UNSET else f"{flag} {value}"


@contextmanager
def worded_as_flags(flags: Mapping[str, str]) -> Iterator[None]:
    """Within the block, :func:`option` names the flags ``flags`` maps arguments (or, for switches,
    whole assignments such as ``"session=False"``) to."""
    token = _FLAGS.set(flags)
    try:
        yield
    finally:
        _FLAGS.reset(token)
