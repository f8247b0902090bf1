"""Scrambled Sobol' points in numpy, bit-identical to ``scipy.stats.qmc.Sobol(d, scramble=True, rng=...)``.

Importing ``scipy.stats`` costs 0.6-1.2 s (it parses the docstrings of every distribution),
more than the planner's whole selection; the candidate pool needs only one scrambled Sobol'
draw. This module computes the same points from scipy's own direction numbers (Joe and Kuo,
criterion D(6), the ``_sobol_direction_numbers.npz`` file that scipy ships) with the same
random draws in the same order:

- the engine draws from a child of the given generator (``rng.spawn(1)[0]``), as scipy does;
- shift: ``d x bits`` random bits (``integers(2, dtype=uint32)``), read as integers;
- linear matrix scramble (LMS): lower-triangular random bit matrices with unit diagonal
  multiply each direction number's bits (mod 2);
- the points are the Gray-code XOR sums of the scrambled direction numbers, shifted, times
  ``2**-bits`` (exact in float64).

Every step is integer arithmetic, so the points are equal, not close;
``tests/test_sobol_points.py`` holds them to scipy's for several dimensions, sizes and seeds.
"""

from __future__ import annotations

import functools
import importlib.util
import zipfile
import zlib
from pathlib import Path

import numpy as np

from optcal.errors import ArgumentError

__all__ = ["BITS", "scrambled_sobol"]

BITS = 30  # scipy's default: 2**30 points at most
_MAXDIM = 21201  # dimensions of the direction numbers


@functools.cache
def _direction_numbers(d: int) -> tuple[np.ndarray, np.ndarray]:
    """``(poly (d,), vinit (d, k))`` as scipy stores them (uint32), the first ``d`` dimensions and the
    ``k`` initial numbers their polynomials' degrees use (at most 18): only that part of the table
    is inflated (the whole, 21201 x 18 in Fortran order, costs ~10 ms, more than the draw)."""
    with zipfile.ZipFile(_table_path()) as table:
        poly = _leading(table, "poly.npy", d, 1)
        k = max(int(p).bit_length() - 1 for p in poly.tolist())
        return poly, _leading(table, "vinit.npy", d, max(k, 1))


def _table_path() -> Path:
    """scipy's file of the direction numbers (found without importing scipy)."""
    spec = importlib.util.find_spec("scipy")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("scipy is not installed: the Sobol' direction numbers come with it (pip install scipy)")
    return Path(next(iter(spec.submodule_search_locations))) / "stats" / "_sobol_direction_numbers.npz"


def _leading(table: zipfile.ZipFile, name: str, rows: int, columns: int) -> np.ndarray:
    """The leading ``rows`` (x ``columns`` of a matrix) of the array ``name`` of an npz file, uint32, read
    (and inflated) only as far as they lie; KeyError where the file is not as scipy writes it."""
    with table.open(name) as f:
        version = np.lib.format.read_magic(f)
        read_header = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
        if version not in read_header:
            raise KeyError(f"{name}: npy format {version}")
        shape, fortran_order, dtype = read_header[version](f)
        if len(shape) not in (1, 2) or shape[0] < rows or (len(shape) == 2 and shape[1] < columns):
            raise KeyError(f"{name}: shape {shape}")
        if len(shape) == 1:
            return np.frombuffer(f.read(rows * dtype.itemsize), dtype=dtype, count=rows).astype(np.uint32)
        n, m = shape
        if fortran_order:  # column by column: the first columns whole
            head = np.frombuffer(f.read(columns * n * dtype.itemsize), dtype=dtype, count=columns * n)
            return head.reshape(columns, n).T[:rows].astype(np.uint32)
        head = np.frombuffer(f.read(rows * m * dtype.itemsize), dtype=dtype, count=rows * m)
        return head.reshape(rows, m)[:, :columns].astype(np.uint32)


def _direction_matrix(d: int) -> np.ndarray:
    """The unscrambled direction numbers ``v`` (d, BITS) uint32 (Bratley and Fox's recurrence)."""
    poly, vinit = _direction_numbers(d)
    v = np.zeros((d, BITS), dtype=np.int64)
    v[0] = 1
    for j in range(1, d):
        p = int(poly[j])
        deg = p.bit_length() - 1
        row = [int(x) for x in vinit[j, :deg]]
        for n in range(deg, BITS):
            new = row[n - deg]
            for k in range(deg):
                if (p >> (deg - 1 - k)) & 1:
                    new ^= row[n - k - 1] << (k + 1)
            row.append(new)
        v[j] = row[:BITS]
    return (v << np.arange(BITS - 1, -1, -1)).astype(np.uint32)


def _bits_of(x: np.ndarray) -> np.ndarray:
    """(..., BITS) the bits of uint32 ``x`` (...), least significant first."""
    return ((x[..., None] >> np.arange(BITS, dtype=np.uint32)) & 1).astype(np.int64)


def scrambled_sobol(d: int, m: int, rng: np.random.Generator) -> np.ndarray:
    """The first ``2**m`` points (2**m, d) in [0, 1) of a scrambled Sobol' sequence.

    The same points as ``scipy.stats.qmc.Sobol(d, scramble=True, rng=rng).random_base2(m)``,
    and the same use of ``rng`` (one child spawned from its seed sequence).
    """
    if isinstance(d, bool) or not isinstance(d, int | np.integer) or not 1 <= d <= _MAXDIM:
        raise ArgumentError("d", f"must be a whole number from 1 to {_MAXDIM}, got {d!r}")
    if isinstance(m, bool) or not isinstance(m, int | np.integer) or not 0 <= m <= BITS:
        raise ArgumentError("m", f"must be a whole number from 0 to {BITS} (2**m points), got {m!r}")
    if not isinstance(rng, np.random.Generator):
        raise ArgumentError("rng", f"must be a numpy Generator, got {type(rng).__name__}")
    try:
        directions = _direction_matrix(d)
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile, zlib.error):
        # scipy moved, renamed or changed its table, or its copy is damaged: its own engine, the same points
        from scipy.stats import qmc

        return qmc.Sobol(d, scramble=True, rng=rng).random_base2(m)
    child = rng.spawn(1)[0]
    shift = child.integers(2, size=(d, BITS), dtype=np.uint32) @ (np.uint32(2) ** np.arange(BITS, dtype=np.uint32))
    ltm = np.tril(child.integers(2, size=(d, BITS, BITS), dtype=np.uint32)).astype(np.int64)
    ltm[:, np.arange(BITS), np.arange(BITS)] = 1
    # LMS: bit b of a scrambled number is the parity of row (BITS-1-b) of ltm, whose column c
    # weighs bit (BITS-1-c), against the number's bits
    flip = ltm[:, ::-1, ::-1]  # flip[d, b, c]: row BITS-1-b, column BITS-1-c
    v_bits = _bits_of(directions)  # (d, j, c)
    scrambled = (np.einsum("dbc,djc->djb", flip, v_bits) & 1) << np.arange(BITS)
    sv = scrambled.sum(axis=2).astype(np.uint32)  # (d, BITS)
    n = 2**m
    k = np.arange(n, dtype=np.uint32)
    gray = k ^ (k >> 1)
    quasi = np.broadcast_to(shift.astype(np.uint32), (n, d)).copy()
    for b in range(min(m, BITS)):
        on = ((gray >> b) & 1).astype(bool)
        quasi[on] ^= sv[:, b]
    return quasi * (1.0 / 2**BITS)
