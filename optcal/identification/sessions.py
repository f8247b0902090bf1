"""Several measuring sessions in one calibration: one base frame per session, the robot shared.

A session is one mounting of the limb beside the measurer (a day, a
re-mount): the joint offsets and geometry are the robot's and are shared;
the base frame ``T_world_base`` changes at each mounting, so each session
``s`` has its own base error ``base.<s>.x … base.<s>.rz`` (same convention as
``base.*``: a small rigid motion right-multiplied in the frame's own axes).
The tool (the adapter bolted to the foot) is shared unless the setup's
``[session] tool_per_session = true``, which gives ``tool.<s>.*`` too.

Sessions come from a ``session`` column of the measurement file (or one file
per session, :func:`concatenate_sessions`). A file with no such column, or a
single value in it, is one session and keeps the names ``base.*`` / ``tool.*``.

Datum with several bases: ``T_base_s · Rz(dq1)`` is another base for every
session at once, so ``offset.q1`` is absorbed by the bases' rotations about
the q1 axis jointly (still one direction, one convention: held at 0, every
base absorbs it); ``offset.q6`` likewise by the tool (by each tool with
``tool_per_session``). The rank is that of one session plus 6 per extra base
(:mod:`optcal.identification.session_rank`: how many poses a session needs).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from optcal.errors import DataError
from optcal.identification.parameters import FRAME_COMPONENTS, Parameter, ParameterRegistry

if TYPE_CHECKING:
    from optcal.files.pose_set import PoseSet

__all__ = ["SESSION_COLUMN", "concatenate_sessions", "pose_sessions", "session_registry"]

SESSION_COLUMN = "session"
_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


def pose_sessions(poses: PoseSet) -> tuple[tuple[str, ...], np.ndarray | None]:
    """``(session names in order of first appearance, (N,) index)`` of a pose set's ``session``
    column; ``((), None)`` without the column or with one value in it (one session)."""
    values = (getattr(poses, "extra", None) or {}).get(SESSION_COLUMN)
    if values is None:
        return (), None
    labels = [str(v).strip() for v in values]
    for row, label in enumerate(labels):
        if not _NAME.match(label):
            pose = poses.labels[row] if poses.labels else str(row + 1)
            raise DataError(
                f"{poses.source}: pose {pose}: column 'session' holds {label!r}; a session name is letters, "
                "digits, '_' or '-' (it names the parameters base.<session>.x …)"
            )
    names = tuple(dict.fromkeys(labels))
    if len(names) < 2:
        return (), None
    return names, np.array([names.index(v) for v in labels], dtype=int)


def session_registry(
    registry: ParameterRegistry, names: Sequence[str], tool_per_session: bool = False
) -> ParameterRegistry:
    """``registry`` with ``base.*`` replaced by ``base.<s>.*`` for each session ``s`` (and
    ``tool.*`` by ``tool.<s>.*`` with ``tool_per_session``), each keeping the frame's prior."""
    groups = ("base", "tool") if tool_per_session else ("base",)
    out: list[Parameter] = []
    for p in registry:
        if p.group not in groups:
            out.append(p)
            continue
        if p.session:
            raise ValueError(f"{p.name} is already a per-session parameter")
        c = p.name.split(".", 1)[1]
        if c != FRAME_COMPONENTS[0]:
            continue  # the whole frame is added at its first component
        for s in names:
            for comp in FRAME_COMPONENTS:
                src = registry[registry.index(f"{p.group}.{comp}")]
                out.append(dataclasses.replace(src, name=f"{p.group}.{s}.{comp}", component=comp, session=s))
    return ParameterRegistry(out)


def concatenate_sessions(pose_sets: Iterable[PoseSet]) -> PoseSet:
    """One :class:`~optcal.files.measurement_file.PoseSet` of several measurement files, each its own
    session (named after the file's stem) unless the file has a ``session`` column."""
    from pathlib import Path

    from optcal.files.pose_set import PoseSet

    sets = list(pose_sets)
    first = sets[0]
    for p in sets[1:]:
        if tuple(p.joint_names) != tuple(first.joint_names):
            raise DataError(f"{p.source}: joints {', '.join(p.joint_names)} differ from {first.source}'s")
        if p.has_orientation != first.has_orientation or (p.p_markers_m is None) != (first.p_markers_m is None):
            raise DataError(
                f"{p.source}: measures {'full poses' if p.has_orientation else 'positions only'} and "
                f"{first.source} does not; give files of one kind to calibrate together"
            )
        if p.marker_labels != first.marker_labels:
            raise DataError(f"{p.source}: markers {p.marker_labels} differ from {first.source}'s")
    sessions: list[str] = []
    stems: dict[str, str] = {}
    for p in sets:
        stem = re.sub(r"[^A-Za-z0-9_-]", "_", Path(p.source).stem) or "session"
        if SESSION_COLUMN in p.extra:
            sessions += [str(v).strip() for v in p.extra[SESSION_COLUMN]]
            continue
        if stem in stems:
            raise DataError(
                f"{p.source} and {stems[stem]} would both be session '{stem}'; rename one or give a "
                "'session' column"
            )
        stems[stem] = p.source
        sessions += [stem] * p.n_poses
    labels = tuple(f"{Path(p.source).stem}:{label}" for p in sets for label in (p.labels or range(1, p.n_poses + 1)))
    cat = np.concatenate
    return PoseSet(
        first.joint_names,
        cat([p.q_rad for p in sets]),
        cat([p.T_world_tool for p in sets]),
        first.has_orientation,
        labels,
        " + ".join(p.source for p in sets),
        {SESSION_COLUMN: sessions},
        None if first.p_markers_m is None else cat([p.p_markers_m for p in sets]),
        first.marker_labels,
        None if first.orientation_values is None or any(p.orientation_values is None for p in sets)
        else cat([p.orientation_values for p in sets]),
    )
