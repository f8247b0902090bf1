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
``tool_per_session``). The rank is that of one session plus 6 per extra base.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from optcal.errors import DataError, IdentifiabilityError
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.parameters import FRAME_COMPONENTS, Parameter, ParameterRegistry

__all__ = [
    "SESSION_COLUMN",
    "concatenate_sessions",
    "minimum_session_poses",
    "pose_sessions",
    "require_session_poses",
    "session_registry",
]

SESSION_COLUMN = "session"
_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


def pose_sessions(poses) -> tuple[tuple[str, ...], np.ndarray | None]:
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


def session_registry(registry: ParameterRegistry, names, tool_per_session: bool = False) -> ParameterRegistry:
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


def minimum_session_poses(problem: IdentificationProblem, seed: int = 0) -> int:
    """The fewest poses one session needs for its own frames to be determined (the others
    measured well): the smallest m for which m random poses in one session (24 in each other)
    reach the rank of a rich design, found numerically on the problem's model."""
    from optcal.identification.identifiability import _r_factor, numerical_rank

    if problem.n_sessions < 2:
        return 1
    rng = np.random.default_rng(seed)
    c = problem.chain
    rich = 24

    def rank(m: int) -> int:
        counts = [m] + [rich] * (problem.n_sessions - 1)
        index = np.repeat(np.arange(problem.n_sessions), counts)
        q = rng.uniform(c.lower_rad, c.upper_rad, size=(index.size, c.n_joints))
        design = problem.replace(
            q_rad=q, T_world_tool_measured=None, p_markers_measured=None, pose_labels=None, session_index=index
        )
        return numerical_rank(_r_factor(design.data_jacobian(design.zero())))[0]

    full = rank(rich)
    for m in range(1, rich):
        if rank(m) == full:
            return m
    return rich


def require_session_poses(problem: IdentificationProblem, identifiability=None) -> None:
    """Raise :class:`~optcal.errors.IdentifiabilityError` naming a session that has fewer poses
    than its base frame needs, or whose poses leave its frame undetermined."""
    if problem.n_sessions < 2:
        return
    minimum = minimum_session_poses(problem)
    counts = np.bincount(problem.session_index, minlength=problem.n_sessions)
    data = "full-pose" if problem.use_orientation else "position-only"
    frames = "base and tool frames" if problem.tool_per_session else "base frame"
    for s, name in enumerate(problem.session_names):
        if counts[s] < minimum:
            raise IdentifiabilityError(
                f"session '{name}' has {counts[s]} pose(s); its {frames} need at least {minimum} "
                f"({data} data): measure more poses in session {name} or remove its rows"
            )
    if identifiability is None:
        return
    reg = problem.parameters
    for name in problem.session_names:
        own = [i for i, p in enumerate(reg) if p.session == name and not p.is_fixed]
        bad = [reg[i].name for i in own if identifiability.determined_by[i] == "convention"]
        if bad:
            raise IdentifiabilityError(
                f"session '{name}': its poses do not determine {', '.join(bad)}; measure at least "
                f"{minimum} poses spread over the joint ranges in session {name}"
            )


def concatenate_sessions(pose_sets) -> object:
    """One :class:`~optcal.files.measurement_file.PoseSet` of several measurement files, each its own
    session (named after the file's stem) unless the file has a ``session`` column."""
    from pathlib import Path

    from optcal.files.measurement_file import PoseSet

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
    sessions, stems = [], {}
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
