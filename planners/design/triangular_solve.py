"""The inverse of a triangular factor by LAPACK's ``dtrtrs``, without importing ``scipy.linalg``.

The selection inverts a Cholesky factor at every greedy, exchange and Frank-Wolfe step
(:func:`lower_inverse`); the plans and certificates keep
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
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["lapack_source", "lower_inverse"]

_Inverse = Callable[[np.ndarray], tuple[np.ndarray, int]]  # L -> (L⁻¹ Fortran-ordered, LAPACK's info)
_Workspace = tuple[np.ndarray, np.ndarray, np.ndarray, ctypes.c_int, tuple[object, ...], tuple[object, ...]]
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
    """``dtrtrs`` of a loaded OpenBLAS through ctypes, on workspaces kept per size: the factor is
    copied into one (its memory as it is: C-ordered as C, else as Fortran), the identity into
    another, and the solution copied out; the pointers and arguments are made once per size."""

    def __init__(self, routine: Callable[..., None]) -> None:
        self._routine = routine
        self._lock = threading.Lock()
        self._sizes: dict[int, _Workspace] = {}

    def _workspace(self, m: int) -> _Workspace:
        if m not in self._sizes:
            a = np.zeros((m, m))  # C-ordered: the factor's memory, read column-major by LAPACK
            x = np.zeros((m, m), order="F")
            eye = np.asfortranarray(np.eye(m))
            n, info = _INT(m), _INT()
            dims = (ctypes.byref(n), ctypes.byref(n), ctypes.c_void_p(a.ctypes.data), ctypes.byref(n),
                    ctypes.c_void_p(x.ctypes.data), ctypes.byref(n), ctypes.byref(info), _ONE, _ONE, _ONE)
            on_c = (_CHARS[False], _TRANS[True], _DIAG, *dims)  # memory of a C-ordered L: Lᵀ column-major
            on_f = (_CHARS[True], _TRANS[False], _DIAG, *dims)  # memory of a Fortran-ordered L: L itself
            self._sizes[m] = (a, x, eye, info, on_c, on_f)
        return self._sizes[m]

    def __call__(self, L: np.ndarray) -> tuple[np.ndarray, int]:
        a, x, eye, info, on_c, on_f = self._workspace(len(L))
        fortran = L.flags.f_contiguous
        with self._lock:  # the workspaces are shared: one solve at a time
            a[...] = L.T if fortran else L
            x[...] = eye
            self._routine(*(on_f if fortran else on_c))
            return x.copy(order="F"), int(info.value)


def _ctypes_solve() -> _Inverse | None:
    """scipy's OpenBLAS's ``dtrtrs`` (:class:`_OpenblasTrtrs`), or None where it is not found."""
    for path in _shipped_openblas():
        try:
            routine = ctypes.CDLL(str(path)).scipy_dtrtrs_
            routine.restype = None
            return _OpenblasTrtrs(routine)
        except (OSError, AttributeError):
            continue
    return None


def _scipy_solve() -> _Inverse:
    from scipy.linalg.lapack import dtrtrs  # the fallback: the same routine, its package imported

    def inverse(L: np.ndarray) -> tuple[np.ndarray, int]:
        eye = np.eye(len(L))
        if L.flags.f_contiguous:
            x, info = dtrtrs(L, eye, lower=1, trans=0)
        else:
            x, info = dtrtrs(L.T, eye, lower=0, trans=1)
        return x, int(info)

    return inverse


@functools.cache
def _solver() -> tuple[_Inverse, str]:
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
    X, info = _solver()[0](np.asarray(L, dtype=float))
    if info != 0:
        raise np.linalg.LinAlgError(f"singular triangular factor: zero at diagonal {info - 1}")
    return X
