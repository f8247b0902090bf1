"""The inverse of a triangular factor by LAPACK's ``dtrtrs``, without importing ``scipy.linalg``.

The selection inverts a Cholesky factor at every greedy, exchange and Frank-Wolfe step
(:func:`optcal.planners.design.design_criteria.lower_inverse`); the plans and certificates keep
their bytes only if it is the very call ``scipy.linalg.solve_triangular(L, I, lower=True)``
makes. Importing ``scipy.linalg`` for it costs 0.3-0.5 s (the package imports scipy's
array-API layer, which imports ``numpy.testing`` and ``numpy.f2py``), more than every
triangular solve of a plan. So the routine is called where scipy's own wrapper
(``scipy.linalg._flapack``) finds it: the OpenBLAS that scipy's wheel ships beside the package
(``scipy.libs/libscipy_openblas*.so``, symbol ``scipy_dtrtrs_``), through ctypes, with the
arguments scipy's wrapper passes (column-major operands, ``uplo``/``trans`` from the layout).
Where that library is not found (another platform, a scipy built against a system LAPACK),
``scipy.linalg.lapack.dtrtrs`` itself is used: the same results, only the import paid.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.util
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["lapack_source", "lower_inverse"]

_Solve = Callable[[np.ndarray, np.ndarray, bool, bool], int]
_INT = ctypes.c_int  # scipy's OpenBLAS has the 32-bit LAPACK interface (its symbols carry no "64_")
_CHARS = {True: ctypes.c_char_p(b"L"), False: ctypes.c_char_p(b"U")}
_TRANS = {False: ctypes.c_char_p(b"N"), True: ctypes.c_char_p(b"T")}
_DIAG = ctypes.c_char_p(b"N")
_ONE = ctypes.c_size_t(1)  # the hidden lengths of the character arguments (gfortran's convention)


def _shipped_openblas() -> list[Path]:
    """The OpenBLAS libraries scipy's wheel ships (Linux: ``scipy.libs``; macOS: ``scipy/.dylibs``)."""
    spec = importlib.util.find_spec("scipy")
    if spec is None or not spec.submodule_search_locations:
        return []
    package = Path(next(iter(spec.submodule_search_locations)))
    return sorted((package.parent / "scipy.libs").glob("libscipy_openblas*.so*")) + sorted(
        (package / ".dylibs").glob("libscipy_openblas*.dylib")
    )


class _OpenblasTrtrs:
    """``dtrtrs`` of a loaded OpenBLAS through ctypes: ``solve(a, b, lower, trans) -> info``, ``b``
    (Fortran-ordered, (n, nrhs)) overwritten by the solution of ``op(a) x = b``, ``a`` Fortran-ordered (n, n)."""

    def __init__(self, routine: Callable[..., None]) -> None:
        self._routine = routine
        self._n, self._nrhs, self._lda, self._ldb, self._info = (_INT() for _ in range(5))
        self._refs = [ctypes.byref(v) for v in (self._n, self._nrhs, self._lda, self._ldb, self._info)]

    def __call__(self, a: np.ndarray, b: np.ndarray, lower: bool, trans: bool) -> int:
        self._n.value, self._nrhs.value = a.shape[0], b.shape[1]
        self._lda.value = self._ldb.value = max(1, a.shape[0])
        n, nrhs, lda, ldb, info = self._refs
        self._routine(
            _CHARS[lower], _TRANS[trans], _DIAG, n, nrhs, ctypes.c_void_p(a.ctypes.data), lda,
            ctypes.c_void_p(b.ctypes.data), ldb, info, _ONE, _ONE, _ONE,
        )
        return int(self._info.value)


def _ctypes_solve() -> _Solve | None:
    """scipy's OpenBLAS's ``dtrtrs`` (:class:`_OpenblasTrtrs`), or None where it is not found."""
    for path in _shipped_openblas():
        try:
            routine = ctypes.CDLL(str(path)).scipy_dtrtrs_
            routine.restype = None
            return _OpenblasTrtrs(routine)
        except (OSError, AttributeError):
            continue
    return None


def _scipy_solve() -> _Solve:
    from scipy.linalg.lapack import dtrtrs  # the fallback: the same routine, its package imported

    def solve(a: np.ndarray, b: np.ndarray, lower: bool, trans: bool) -> int:
        x, info = dtrtrs(a, b, lower=int(lower), trans=int(trans))
        b[...] = x
        return int(info)

    return solve


@functools.cache
def _solver() -> tuple[_Solve, str]:
    found = _ctypes_solve()
    return (found, "scipy's OpenBLAS through ctypes") if found else (_scipy_solve(), "scipy.linalg.lapack")


def lapack_source() -> str:
    """Which ``dtrtrs`` :func:`lower_inverse` calls (a sentence for tests and benchmarks)."""
    return _solver()[1]


def lower_inverse(L: np.ndarray) -> np.ndarray:
    """``L⁻¹`` (m, m), Fortran-ordered, of a lower-triangular float64 L with a nonzero diagonal.

    ``scipy.linalg.solve_triangular(L, I, lower=True)`` bit for bit and in its layout: dtrtrs on
    L (``uplo="L"``) when L is Fortran-ordered, else on L's memory read column-major, i.e. on Lᵀ
    (``uplo="U"``, ``trans="T"``). Raises ``np.linalg.LinAlgError`` on a zero on the diagonal.
    """
    solve, _ = _solver()
    m = len(L)
    X = np.asfortranarray(np.eye(m))
    if L.flags.f_contiguous:
        info = solve(L, X, True, False)
    else:
        a = L.T if L.flags.c_contiguous else np.asfortranarray(L.T)
        info = solve(a, X, False, True)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular triangular factor: zero at diagonal {info - 1}")
    return X
