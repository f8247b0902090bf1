"""Exceptions of optcal, rooted at :class:`OptcalError`.

Every message names what to fix: the file, row, column, key, argument or the
valid values. The command line prints the message on one line and exits with
code 2. The classes say what the user must fix:

- :class:`SetupError`: the setup file (TOML) or a value in it;
- :class:`DataError`: a pose list or measurement file (CSV);
- :class:`ModelError`: a robot model (URDF) that is not a usable chain;
- :class:`ArgumentError`: an argument of a library call (a flag on the command
  line): it carries the argument's name, so the command line can name its flag;
- :class:`OutputError`: an output path that cannot or must not be written;
- :class:`IdentifiabilityError`: the data cannot determine what is asked;
- :class:`SolverError`: a solver failed numerically (reported, never hidden).

:class:`ArgumentError` is also a :class:`ValueError`, as the array APIs it
guards raised before.
"""

from __future__ import annotations

__all__ = [
    "ArgumentError",
    "ConventionError",
    "DataError",
    "IdentifiabilityError",
    "ModelError",
    "OptcalError",
    "OutputError",
    "SetupError",
    "SolverError",
]


class OptcalError(Exception):
    """Base class of every error optcal raises on purpose."""


class SetupError(OptcalError):
    """The setup file (TOML) or a value given in it is invalid."""


class DataError(OptcalError):
    """A pose list or measurement file (CSV) is invalid."""


class ConventionError(DataError):
    """The data fit far better read with other units or another orientation convention."""


class ModelError(OptcalError):
    """A robot model cannot be loaded or is not a usable serial chain."""


class OutputError(OptcalError):
    """An output path cannot be written (an OS error), or must not be (an input, a special file, locked)."""


class IdentifiabilityError(OptcalError):
    """The data cannot determine what the calibration needs (e.g. too few poses)."""


class SolverError(OptcalError):
    """A solver failed numerically (reported, never hidden)."""


class ArgumentError(OptcalError, ValueError):
    """An argument of a library call is invalid.

    ``ArgumentError("pool_size", "must be >= 1, got 0")`` reads
    ``"pool_size must be >= 1, got 0"``; :meth:`for_flag` gives the same rule
    for a command-line flag (``"--pool must be >= 1, got 0"``). With
    ``rule=None`` the first argument is the whole message (no argument named).

    Attributes:
        argument: the argument's name in the library call, or None.
        rule: what it must be (the message without the name).
    """

    def __init__(self, argument: str, rule: str | None = None) -> None:
        if rule is None:
            self.argument, self.rule = None, argument
            super().__init__(argument)
        else:
            self.argument, self.rule = argument, rule
            super().__init__(f"{argument} {rule}")

    def for_flag(self, flag: str) -> str:
        """The message with the argument named as a command-line flag."""
        return f"{flag} {self.rule}" if self.argument is not None else str(self)
