"""Copies of an identification problem: with some constructor arguments changed, or on some poses.

:meth:`IdentificationProblem.replace <optcal.identification.identification_problem.IdentificationProblem.replace>`
and :meth:`~optcal.identification.identification_problem.IdentificationProblem.subset` call these.
"""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from optcal.identification.identification_problem import IdentificationProblem

__all__ = ["pose_subset", "replaced"]


_ARGUMENTS: dict[str, tuple[str, ...]] = {}  # class -> its constructor's argument names


def _arguments(kind: type) -> tuple[str, ...]:
    """The constructor's argument names: what a copy carries over."""
    key = f"{kind.__module__}.{kind.__qualname__}"
    if key not in _ARGUMENTS:
        _ARGUMENTS[key] = tuple(inspect.signature(kind).parameters)
    return _ARGUMENTS[key]


def replaced(problem: IdentificationProblem, **changes: Any) -> IdentificationProblem:
    """A copy of ``problem`` with some constructor arguments changed (e.g. ``T_world_tool_measured=None``).

    Other poses drop the loads (they were the old poses'); another registry carries the torque
    point over by parameter name (new parameters at nominal).
    """
    kind = type(problem)
    kw = {name: getattr(problem, name) for name in _arguments(kind)}
    kw["session_index"] = problem.session_index if problem.session_names else None
    kw.update(changes)
    if "q_rad" in changes and "wrench" not in changes and problem.wrench is not None:
        if np.shape(changes["q_rad"])[0] != problem.n_poses:  # other poses: the loads were this set's
            kw["wrench"] = None
    new = kw["parameters"]
    if kw["torque_point"] is not None and new is not problem.parameters and "torque_point" not in changes:
        # another registry: carry the torque point over by name (new parameters at nominal)
        old = dict(zip(problem.parameters.names, kw["torque_point"], strict=True))
        kw["torque_point"] = np.array([old.get(name, 0.0) for name in new.names])
    return kind(**kw)


def pose_subset(problem: IdentificationProblem, pose_index: npt.ArrayLike | slice) -> IdentificationProblem:
    """``problem`` restricted to some poses: ``pose_index`` indices, a boolean mask or a slice (then the
    arrays are views)."""
    idx = pose_index if isinstance(pose_index, slice) else np.asarray(pose_index)
    meas = None if problem.T_world_tool_measured is None else problem.T_world_tool_measured[idx]
    markers = None if problem.p_markers_measured is None else problem.p_markers_measured[idx]
    labels = (
        problem.pose_labels[idx]
        if isinstance(idx, slice)
        else tuple(np.asarray(problem.pose_labels, dtype=object)[idx])
    )
    return replaced(
        problem,
        q_rad=problem.q_rad[idx],
        T_world_tool_measured=meas,
        pose_labels=labels,
        p_markers_measured=markers,
        session_index=problem.session_index[idx],
        wrench=None if problem.wrench is None else problem.wrench[idx],
    )
