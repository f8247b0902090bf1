"""How the reports write numbers: percentages, two significant digits, a missing std as a dash."""

from __future__ import annotations

import numpy as np

__all__ = ["percent", "std_text", "two_digits"]


def percent(v: float | None) -> str:
    """A fraction as a percentage with one decimal (``0.123`` -> ``12.3 %``); a dash for None."""
    return "—" if v is None else f"{100 * v:.1f} %"


def two_digits(v: float) -> str:
    """Two significant digits, trailing zeros kept (``0.010``, not ``0.01``)."""
    return f"{v:#.2g}".rstrip(".")


def std_text(v) -> str:
    """A std with two significant digits, ``—`` when missing or not finite."""
    return "—" if v is None or not np.isfinite(v) else two_digits(v)
