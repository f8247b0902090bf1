"""Argument checks shared by the pose-selection modules (scipy's style: name the argument and the rule).

Shapes as in :mod:`optcal.planners.design.design_criteria`: candidate blocks (N, r, m), a prior
F0 (m, m), a column scaling (m,), test blocks (T, r', m). Every check raises
:class:`optcal.errors.ArgumentError` with the argument's name and the rule it broke.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError

__all__ = [
    "CRITERIA",
    "G_MODES",
    "as_blocks",
    "as_indices",
    "as_int",
    "as_prior",
    "as_scale",
    "check_criterion",
    "check_ridge",
    "sorted_distinct",
]

CRITERIA = ("D", "A", "E", "O1", "O2", "O3", "O4", "G")
G_MODES = ("max", "mean")
# Relative symmetry / PSD tolerance on a user's prior.
_PRIOR_TOL = 1e-9


def as_blocks(blocks: npt.ArrayLike, name: str = "blocks") -> np.ndarray:
    try:
        a = np.asarray(blocks, dtype=float)
    except (TypeError, ValueError) as err:
        raise ArgumentError(name, "must be a numeric array of shape (N, r, m)") from err
    if a.ndim != 3 or min(a.shape) < 1:
        raise ArgumentError(name, f"must have shape (N, r, m) with N, r, m >= 1, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ArgumentError(name, "has non-finite entries (nan or inf)")
    return a


def as_int(value: object, name: str, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ArgumentError(name, f"must be an integer, got {value!r}")
    number = int(value)
    if number < low or (high is not None and number > high):
        rule = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ArgumentError(name, f"must be {rule}, got {number}")
    return number


def sorted_distinct(a: np.ndarray) -> np.ndarray:
    """``np.unique(a)`` of a 1-D array, without the import of ``numpy.ma`` (~15 ms) that numpy 2.4's
    ``unique`` makes for its masked-array check (the same values, sorted)."""
    s = np.sort(np.asarray(a).reshape(-1))
    return s[np.concatenate([[True], s[1:] != s[:-1]])] if s.size else s


def as_indices(indices: npt.ArrayLike, n: int, name: str) -> np.ndarray:
    a = np.asarray(indices)
    if a.size == 0:
        return np.zeros(0, dtype=np.intp)
    if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer):
        raise ArgumentError(
            name, f"must be a 1-D sequence of integer indices, got {a.dtype} of shape {a.shape}"
        )
    if a.min() < 0 or a.max() >= n:
        raise ArgumentError(name, f"has indices outside [0, {n - 1}]: {a[(a < 0) | (a >= n)].tolist()}")
    if sorted_distinct(a).size != a.size:
        raise ArgumentError(name, "has repeated indices (a design holds distinct poses)")
    return a.astype(np.intp)


def as_prior(F0: npt.ArrayLike | None, m: int) -> np.ndarray:
    if F0 is None:
        return np.zeros((m, m))
    f = np.asarray(F0, dtype=float)
    if f.shape != (m, m):
        raise ArgumentError("F0", f"must have shape (m, m) = ({m}, {m}), got {f.shape}")
    if not np.isfinite(f).all():
        raise ArgumentError("F0", "has non-finite entries")
    size = np.abs(f).max()
    if np.abs(f - f.T).max() > _PRIOR_TOL * size:
        raise ArgumentError("F0", "must be symmetric")
    f = 0.5 * (f + f.T)
    if size > 0 and np.linalg.eigvalsh(f)[0] < -_PRIOR_TOL * m * size:
        raise ArgumentError("F0", "must be positive semidefinite (it is an information matrix)")
    return f


def as_scale(scale: npt.ArrayLike | None, m: int) -> np.ndarray | None:
    if scale is None:
        return None
    s = np.asarray(scale, dtype=float)
    if s.shape != (m,):
        raise ArgumentError("scale", f"must have shape (m,) = ({m},), got {s.shape}")
    if not (np.isfinite(s).all() and (s > 0).all()):
        raise ArgumentError("scale", "must be finite and > 0 (it divides the Jacobian's columns)")
    return s


def check_criterion(
    criterion: str, test_blocks: npt.ArrayLike | None, g_mode: str, m: int
) -> np.ndarray | None:
    if criterion not in CRITERIA:
        raise ArgumentError("criterion", f"must be one of {', '.join(CRITERIA)}; got {criterion!r}")
    if g_mode not in G_MODES:
        raise ArgumentError("g_mode", f"must be 'max' or 'mean', got {g_mode!r}")
    if criterion != "G":
        return None
    if test_blocks is None:
        raise ArgumentError("test_blocks", "(T, r, m) is required for criterion 'G'")
    b = as_blocks(test_blocks, "test_blocks")
    if b.shape[2] != m:
        raise ArgumentError("test_blocks", f"must have m = {m} columns like the blocks, got shape {b.shape}")
    return b


def check_ridge(ridge: float) -> None:
    """Refuse a ridge (relative to each column's information) that is not finite and > 0."""
    if not (np.isfinite(ridge) and ridge > 0):
        raise ArgumentError("ridge", f"must be finite and > 0, got {ridge!r}")
