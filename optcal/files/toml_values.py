"""Checked values of a TOML table: strict keys, finite vectors, numbers in range.

Each error is a :class:`~optcal.errors.SetupError` that names the file, the key and the
rule it breaks (the valid keys, the count and range of numbers).
"""

from __future__ import annotations

import math
from collections.abc import Collection

import numpy as np

from optcal.errors import OptcalError, SetupError

__all__ = ["check_keys", "finite_vector", "nonneg_number", "positive_number"]


def check_keys(
    where: str, table: object, valid: Collection[str], path: str, error: type[OptcalError] = SetupError
) -> None:
    """Strict keys: ``table`` must be a table whose every key is in ``valid``.

    The one strict-keys check of every TOML file optcal reads (the setup's tables, a truth
    file, a capsule model, the planner's tables). Raises ``error`` naming the file ``path``,
    the table ``where`` (``""``: the file's top level), the unknown key and the valid keys.
    """
    if not isinstance(table, dict):
        raise error(f"{path}: {where or 'the file'} must be a table, got {table!r}")
    for key in table:
        if key not in valid:
            place = f" in {where}" if where else ""
            raise error(f"{path}: unknown key '{key}'{place}; valid keys: {', '.join(sorted(valid))}")


def finite_vector(
    value: object, n: int, what: str, path: str, nonneg: bool = False, bound: float | None = None
) -> np.ndarray:
    """``value`` as (n,) floats: TOML numbers only (no strings, no booleans), finite, within ``±bound``."""
    if not isinstance(value, list | tuple) or len(value) != n:
        raise SetupError(f"{path}: {what} must be a list of {n} numbers, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise SetupError(f"{path}: {what} must be a list of {n} numbers (not text or true/false), got {value!r}")
    arr = np.array(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise SetupError(f"{path}: {what} must be finite numbers, got {value!r}")
    if nonneg and np.any(arr < 0):
        raise SetupError(f"{path}: {what} must be >= 0 (0 = fixed), got {value!r}")
    if bound is not None and np.any(np.abs(arr) > bound):
        raise SetupError(f"{path}: {what} must lie within ±{bound:g} (a physical value), got {value!r}")
    return arr


def nonneg_number(value: object, what: str, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise SetupError(f"{path}: {what} must be a finite number >= 0, got {value!r}")
    return float(value)


def positive_number(value: object, what: str, path: str, bound: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SetupError(f"{path}: {what} must be a number, got {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise SetupError(f"{path}: {what} must be a finite number > 0, got {value!r}")
    if bound is not None and value > bound:
        raise SetupError(f"{path}: {what} must be at most {bound:g} (a physical value), got {value!r}")
    return float(value)
