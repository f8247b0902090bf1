"""Floats as text, as every file writes them: the shortest string that reads back to the same float."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError

__all__ = ["format_float", "format_floats", "yaml_float", "yaml_floats"]


def format_float(v: float) -> str:
    """Shortest round-trip representation of a float."""
    return repr(float(v))


def format_floats(values: npt.ArrayLike) -> list[Any]:
    """:func:`format_float` of every element of an array (1-D or more), nested as ``values.tolist()``
    nests them (a vector's strings, a matrix's rows of strings): the same strings, each distinct
    float formatted once (a trajectory repeats its rows at every dwell, its rates are often zero),
    without a numpy scalar made per element."""
    a = np.asarray(values, dtype=float)
    if a.ndim == 0:
        raise ArgumentError("values", "must be an array (1-D or more), got a single number: use format_float")
    if a.size < _FEW:
        return _reprs(a.tolist())
    # distinct by their bits: 0.0 and -0.0 compare equal but are written apart
    bits, where = np.unique(np.ascontiguousarray(a).view(np.int64), return_inverse=True)
    text = np.array(list(map(repr, bits.view(np.float64).tolist())), dtype=object)
    return text[where.reshape(a.shape)].tolist()


def yaml_float(v: float) -> str:
    """:func:`format_float` as YAML 1.1 reads a float: an exponent without a point gets ``.0``
    (``1e-05`` -> ``1.0e-05``, the same float). PyYAML, which ROS 2's Python tools parse messages and
    parameters with, reads ``1e-05`` as a string (its float needs a point); PyYAML's own writer does this too."""
    return _yaml_text(repr(float(v)))


def yaml_floats(values: npt.ArrayLike) -> list[Any]:
    """:func:`format_floats` with :func:`yaml_float`'s strings (the same floats, read as floats by YAML 1.1)."""
    return _yaml_nested(format_floats(values))


def _yaml_text(text: str) -> str:
    return text.replace("e", ".0e", 1) if "e" in text and "." not in text else text


def _yaml_nested(v: list[Any]) -> list[Any]:
    return [_yaml_nested(row) if isinstance(row, list) else _yaml_text(row) for row in v]


_FEW = 64  # elements: fewer are formatted one by one (finding the distinct ones costs more than it saves)


def _reprs(v: list[Any]) -> list[Any]:
    return [_reprs(row) for row in v] if v and isinstance(v[0], list) else list(map(repr, v))
