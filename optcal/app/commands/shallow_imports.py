"""Import the solver's scipy stack near the bottom of the call stack.

Python 3.11 keeps frames in 16 KB chunks and frees a chunk as soon as it is empty. Importing
``scipy.optimize`` runs tens of thousands of short calls (its docstring parsing); imported from
deep inside optcal's own import chain, those calls sat on a chunk boundary, and each one mapped
and unmapped a chunk: 19k ``mmap``/``munmap`` pairs and ~0.1 s of system time in ``calibrate``,
more than the solve. Imported from the command itself, a few frames deep, it costs what the bare
import costs. Same modules, same results; only the depth changes.
"""

from __future__ import annotations

__all__ = ["shallow_imports"]


def shallow_imports() -> None:
    """Import ``scipy.optimize`` now, a few frames deep (see the module's docstring)."""
    import scipy.optimize  # noqa: F401
