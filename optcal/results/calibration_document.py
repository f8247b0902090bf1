"""A ``calibration.json`` checked as a document before anything is computed from it.

What ``compare`` reads, each checked with the key named in the error: the
``robot`` block (its limb, joints, joint types, links, measurer); every
parameter's ``value`` (a finite number), ``std`` (none, or a finite number
>= 0; > 0 where the data determine it), ``unit`` and ``determined_by``; the
``correlation`` block, whose ``names`` are parameters of the file, each once,
and whose ``matrix`` is a correlation matrix: square of that size, finite,
symmetric, unit diagonal, entries within ±1 and positive semi-definite. A
hand-edited or truncated file is refused, never turned into a verdict.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from optcal.errors import DataError

__all__ = ["DETERMINED_BY", "ROBOT_KEYS", "check_calibration_document", "check_estimates"]

ROBOT_KEYS = ("limb", "joints", "joint_types", "base_link", "tip_link", "measurer")
DETERMINED_BY = ("data", "prior", "fixed", "convention")
_TOLERANCE = 1e-6  # the file's correlations are written with full precision; this is rounding


def _number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _parameter(name: str, p: object, label: str) -> None:
    where = f"{label}: parameters.{name}"
    if not isinstance(p, dict):
        raise DataError(f"{where} must be a table with value, std, unit and determined_by")
    if not _number(p.get("value")):
        raise DataError(f"{where}.value is {p.get('value')!r}, not a finite number; recalibrate to get the file back")
    std = p.get("std")
    if std is not None and not (_number(std) and std >= 0):
        raise DataError(f"{where}.std is {std!r}, not a finite number >= 0 (or null)")
    if p.get("determined_by") not in DETERMINED_BY:
        raise DataError(f"{where}.determined_by is {p.get('determined_by')!r}; valid: {', '.join(DETERMINED_BY)}")
    if p.get("determined_by") == "data" and not (std and std > 0):
        raise DataError(f"{where}: determined by the data but its std is {std!r}; a data-determined std is > 0")
    if not isinstance(p.get("unit"), str):
        raise DataError(f"{where}.unit is {p.get('unit')!r}, not a unit (deg, mm, ...)")


def _correlation(doc: Mapping[str, Any], label: str) -> None:
    corr = doc.get("correlation")
    if corr is None:
        return
    names, matrix = (corr.get(k) if isinstance(corr, dict) else None for k in ("names", "matrix"))
    if not isinstance(names, list) or not isinstance(matrix, list):
        raise DataError(f"{label}: correlation must hold names (a list) and matrix (a list of rows)")
    unknown = [n for n in names if n not in doc["parameters"]]
    if unknown or len(set(map(str, names))) != len(names):
        bad = unknown[0] if unknown else next(n for n in names if names.count(n) > 1)
        raise DataError(f"{label}: correlation.names holds {bad!r} {'twice' if not unknown else 'which is no parameter'}")
    n = len(names)
    if len(matrix) != n or any(not isinstance(row, list) or len(row) != n for row in matrix):
        raise DataError(f"{label}: correlation.matrix must be {n} x {n} (one row and column per name)")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for row in matrix for v in row):
        raise DataError(f"{label}: correlation.matrix holds entries that are not numbers")
    R = np.array(matrix, dtype=float)
    rule = None
    if not np.all(np.isfinite(R)):
        rule = "holds entries that are not finite"
    elif not np.allclose(R, R.T, rtol=0, atol=_TOLERANCE):
        rule = "is not symmetric"
    elif not np.allclose(np.diag(R), 1.0, rtol=0, atol=_TOLERANCE):
        rule = "has a diagonal other than 1"
    elif np.abs(R).max(initial=0.0) > 1 + _TOLERANCE:
        rule = "has entries beyond ±1"
    elif n and np.linalg.eigvalsh((R + R.T) / 2).min() < -_TOLERANCE * n:
        rule = "is not positive semi-definite"
    if rule:
        raise DataError(f"{label}: correlation.matrix {rule}: not a correlation matrix; recalibrate to get the file back")


def check_estimates(doc: Mapping[str, Any], label: str) -> None:
    """Check a document's ``parameters`` and ``correlation`` (see the module docstring)."""
    if not isinstance(doc.get("parameters"), dict):
        raise DataError(f"{label}: has no 'parameters' table; give a calibration.json written by optcal calibrate")
    for name, p in doc["parameters"].items():
        _parameter(name, p, label)
    _correlation(doc, label)


def check_calibration_document(doc: object, label: str) -> dict[str, Any]:
    """Check ``doc`` (a parsed ``calibration.json``; ``label`` names it in errors); returns its ``robot`` block."""
    if not isinstance(doc, dict) or doc.get("schema") != "optcal.calibration/2":
        raise DataError(f"{label}: not an optcal calibration (schema optcal.calibration/2); give a calibration.json")
    robot = doc.get("robot")
    if not isinstance(robot, dict) or not isinstance(doc.get("parameters"), dict):
        raise DataError(f"{label}: has no 'robot' block (written by an older optcal); recalibrate it to compare")
    missing = [k for k in ROBOT_KEYS if k not in robot]
    if missing:
        raise DataError(f"{label}: robot has no {', '.join(missing)}; give the calibration.json optcal wrote")
    check_estimates(doc, label)
    return robot
