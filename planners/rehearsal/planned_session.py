"""The session a rehearsal drives, read from a plan folder: the limb's trajectory, the planned measurer, the moves.

A plan folder (what ``optcal plan`` writes, or a hand-made one) holds

- ``leg_trajectory.yaml`` (required): the limb's ``trajectory_msgs/JointTrajectory``,
  the very file the lab's ``joint_trajectory_controller`` executes; the
  rehearsal drives the limb along it as the controller samples it
  (:mod:`optcal.planners.session.controller_interpolation`), whatever made its points;
- ``session.csv`` (required): the planned waypoints (``t_s``, the limb's joints,
  the measurer's joints [deg], ``measure`` = the pose id measured there); its
  first row is the measurer's start configuration (set before bolting), its
  measuring rows cut the session into moves and dwells: pose ``k``'s dwell runs
  from its measuring row through the rows after it at the same joints; the
  moves run between the dwells (home to the first pose, ..., the last back home);
- ``plan.json`` (optional): the measurer's branch and each move's planned clearance;
- ``plan.csv`` (optional): planned loads (``fx … mz`` rows ``k.1, k.2, …``),
  applied in turn during pose ``k``'s dwell, which is split into equal parts:
  unloaded first, then each load.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from optcal.errors import DataError
from optcal.files.input_file import input_path, read_input_text
from optcal.files.measurement_file import read_poses
from optcal.files.setup_file import Setup
from optcal.files.units import deg_to_rad
from optcal.option_words import option
from optcal.planners.plan.trajectory_file import read_joint_trajectory
from optcal.planners.session.controller_interpolation import JointTrajectory

__all__ = ["PlannedSession", "Segment", "read_planned_session"]

_SAME_JOINTS_RAD = 1e-9  # rows of one dwell repeat the pose's joints to rounding
_END_TOLERANCE_S = 1e-3  # session.csv and the trajectory must end together


@dataclass(frozen=True)
class Segment:
    """One move or dwell of the session.

    Attributes:
        kind: ``"move"`` or ``"dwell"``.
        label: ``"home -> pose 3"``, ``"pose 3"``.
        start_s, end_s: its time span from the session's start [s].
        from_pose, to_pose: pose ids of a move's ends (0 = home); a dwell's pose in both.
        wrench: (6,) ``[fx, fy, fz, mx, my, mz]`` [N, N·m] applied to the tool during a loaded
            part of a dwell, else None.
    """

    kind: str
    label: str
    start_s: float
    end_s: float
    from_pose: int
    to_pose: int
    wrench: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class PlannedSession:
    """A plan folder's session (W waypoints of ``session.csv``; SI units).

    Attributes:
        folder: the plan folder.
        trajectory: the limb's trajectory (``leg_trajectory.yaml``), in the setup's joint order.
        t_s: (W,) waypoint times [s]; q_limb_rad: (W, n); q_measurer_rad: (W, m) planned joints.
        measure: (W,) pose id measured at each waypoint, 0 elsewhere.
        segments: the moves and dwells in time order.
        branch: the measurer's IK branch the plan keeps (``plan.json``), or None.
        planned_clearance_m: (moves,) each move's least planned clearance [m] (``plan.json``;
            inf: unchecked), or None.
        wrench_frame: axes of the loads, ``"tool"`` or ``"world"`` (the setup's ``[measurements]``).
        inputs: the files read.
    """

    folder: Path
    trajectory: JointTrajectory
    t_s: np.ndarray
    q_limb_rad: np.ndarray
    q_measurer_rad: np.ndarray
    measure: np.ndarray
    segments: tuple[Segment, ...]
    branch: int | None
    planned_clearance_m: np.ndarray | None
    wrench_frame: str
    inputs: tuple[str, ...]

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s

    @property
    def moves(self) -> tuple[Segment, ...]:
        return tuple(s for s in self.segments if s.kind == "move")

    def planned_measurer_rad(self, t_s: np.ndarray) -> np.ndarray:
        """The planned measurer joints (M, m) [rad] at times (M,), linear between waypoints."""
        return np.stack([np.interp(t_s, self.t_s, col) for col in self.q_measurer_rad.T], axis=1)


def _column(values: Sequence[str], name: str, source: str, parse: Callable[[str], float]) -> np.ndarray:
    out = []
    for row, text in enumerate(values):
        try:
            value = parse(text)
        except ValueError:
            raise DataError(f"{source}:{row + 2}: column '{name}' holds {text!r}; give a number") from None
        if not math.isfinite(value):  # a NaN waypoint would be driven (or refused as out of reach)
            raise DataError(f"{source}:{row + 2}: column '{name}' is {text.strip()}; every value must be finite")
        out.append(value)
    return np.asarray(out)


def _waypoints(path: Path, setup: Setup) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    poses = read_poses(path, setup.chain.joint_names, prismatic=setup.chain.prismatic)
    measurer = setup.planning_measurer()
    missing = [c for c in ("t_s", "measure", *measurer.joint_names) if c not in poses.extra]
    if missing:
        raise DataError(
            f"{path}: session.csv needs the columns t_s, the limb's joints, {', '.join(measurer.joint_names)} "
            f"and measure; missing: {', '.join(missing)}"
        )
    t = _column(poses.extra["t_s"], "t_s", str(path), float)
    a = np.stack([_column(poses.extra[j], j, str(path), float) for j in measurer.joint_names], axis=1)
    measure = _column(poses.extra["measure"], "measure", str(path), lambda s: int(s) if s.strip() else 0)
    if np.any(np.diff(t) < 0) or not np.all(np.isfinite(t)):
        row = int(np.flatnonzero(~(np.diff(t) >= 0))[0]) + 3 if t.size > 1 else 2
        raise DataError(f"{path}:{row}: t_s must never decrease (the waypoints in time order)")
    return t, poses.q_rad, deg_to_rad(a), measure.astype(int)


def _trajectory(path: Path, setup: Setup) -> JointTrajectory:
    names = setup.chain.joint_names
    traj, _ = read_joint_trajectory(path, (), "plan")  # the joints are checked as a set below
    if sorted(traj.joint_names) != sorted(names):
        raise DataError(
            f"{path}: joint_names {', '.join(traj.joint_names)} are not the setup's limb joints {', '.join(names)}"
        )
    order = [traj.joint_names.index(n) for n in names]
    v, acc = traj.velocities, traj.accelerations
    return JointTrajectory(
        tuple(names),
        traj.t_s,
        traj.positions[:, order],
        None if v is None else v[:, order],
        None if acc is None else acc[:, order],
    )


def _loads(path: Path, setup: Setup) -> dict[int, np.ndarray]:
    """Pose id -> (L, 6) wrenches of its loaded rows ``k.1, k.2, …`` in ``plan.csv``."""
    if not path.is_file():
        return {}
    poses = read_poses(path, setup.chain.joint_names, prismatic=setup.chain.prismatic)
    if poses.wrench is None:
        return {}
    out: dict[int, list[np.ndarray]] = {}
    for label, w in zip(poses.labels, poses.wrench, strict=True):
        head, _, tail = str(label).partition(".")
        if tail and head.isdigit() and np.any(w != 0):
            out.setdefault(int(head), []).append(w)
    return {k: np.array(v) for k, v in out.items()}


def _segments(
    t: np.ndarray, q: np.ndarray, measure: np.ndarray, end_s: float, loads: Mapping[int, np.ndarray]
) -> tuple[Segment, ...]:
    rows = np.flatnonzero(measure > 0)
    segments: list[Segment] = []
    here, since = 0, float(t[0])
    for r in rows:
        pose = int(measure[r])
        last = r
        while last + 1 < t.size and np.max(np.abs(q[last + 1] - q[r])) <= _SAME_JOINTS_RAD:
            last += 1
        start, stop = float(t[r]), float(t[last])
        if start > since:
            segments.append(Segment("move", f"{_node(here)} -> {_node(pose)}", since, start, here, pose))
        parts: list[np.ndarray | None] = [None, *loads.get(pose, [])]
        edges = np.linspace(start, stop, len(parts) + 1)
        for k, w in enumerate(parts):
            label = f"pose {pose}" if w is None else f"pose {pose} load {k}"
            segments.append(Segment("dwell", label, float(edges[k]), float(edges[k + 1]), pose, pose, w))
        here, since = pose, stop
    if end_s > since:
        segments.append(Segment("move", f"{_node(here)} -> home", since, end_s, here, 0))
    return tuple(segments)


def _node(pose: int) -> str:
    return "home" if pose == 0 else f"pose {pose}"


def _plan_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    try:
        doc = json.loads(read_input_text(path, "plan file", DataError))
    except json.JSONDecodeError as err:
        raise DataError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(doc, dict):
        raise DataError(f"{path}: not a plan.json (a table with 'session'); give the file optcal plan wrote")
    session = doc.get("session") or {}
    if not isinstance(session, dict):
        raise DataError(f"{path}: 'session' must be a table (optcal plan's), got {type(session).__name__}")
    moves = session.get("transitions") or []
    ok = isinstance(moves, list) and all(isinstance(m, dict) for m in moves)
    clear = [m.get("min_clearance_mm") for m in moves] if ok else []
    if not ok or not all(c is None or (isinstance(c, int | float) and not isinstance(c, bool)) for c in clear):
        raise DataError(f"{path}: session.transitions must be a list of tables with min_clearance_mm a number or null")
    branch = session.get("measurer_branch")
    if branch is not None and (isinstance(branch, bool) or not isinstance(branch, int)):
        raise DataError(f"{path}: session.measurer_branch must be a whole number or null, got {branch!r}")
    return session


def read_planned_session(folder: str | Path, setup: Setup) -> PlannedSession:
    """Read a plan folder (see the module docstring) for ``setup``'s limb and measurer."""
    root = input_path(folder, "plan", "a plan folder (the folder optcal plan wrote)")
    if not root.is_dir():
        raise DataError(f"{root}: not a folder; {option('plan')} names the folder optcal plan wrote (leg_trajectory.yaml, session.csv)")
    for name in ("leg_trajectory.yaml", "session.csv"):
        if not (root / name).is_file():
            raise DataError(f"{root}: has no {name}; give the folder `optcal plan` wrote (with its session)")
    traj = _trajectory(root / "leg_trajectory.yaml", setup)
    t, q, a, measure = _waypoints(root / "session.csv", setup)
    if abs(t[-1] - traj.duration_s) > _END_TOLERANCE_S or abs(t[0] - traj.t_s[0]) > _END_TOLERANCE_S:
        raise DataError(
            f"{root}: session.csv runs {t[0]:.3f}-{t[-1]:.3f} s but leg_trajectory.yaml {traj.t_s[0]:.3f}-"
            f"{traj.duration_s:.3f} s: the two files are not of one plan"
        )
    session = _plan_json(root / "plan.json")
    moves = session.get("transitions") or []
    clearance = None
    if moves:
        clearance = np.array([np.inf if m.get("min_clearance_mm") is None else m["min_clearance_mm"] / 1e3 for m in moves])
    branch = session.get("measurer_branch")
    inputs = [str(root / n) for n in ("leg_trajectory.yaml", "session.csv", "plan.json", "plan.csv") if (root / n).is_file()]
    return PlannedSession(
        folder=root,
        trajectory=traj,
        t_s=t,
        q_limb_rad=q,
        q_measurer_rad=a,
        measure=measure,
        segments=_segments(t, q, measure, traj.duration_s, _loads(root / "plan.csv", setup)),
        branch=int(branch) if isinstance(branch, int) else None,
        planned_clearance_m=clearance,
        wrench_frame=setup.measurements.wrench_frame,
        inputs=tuple(inputs),
    )
