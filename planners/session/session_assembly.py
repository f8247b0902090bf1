"""Assemble a chained session: time every move of the tour and lay out its time line.

The tour (:mod:`.session_order`) is a list of k + 1 moves, each a chain of
nodes (via-poses where a direct move is infeasible): home -> the k poses ->
home, or, resumed, where the robots stand -> the poses -> where the session
began. Every piece of every move is checked again over the elbow band and
timed by its time law (:mod:`.timed_move`); the time line then puts them one
after the other: at each pose the robots stand for one ``dwell_s`` per
measurement (the unloaded one, then each loaded one), at a via-pose they do not
stop longer than the law's rest. :func:`with_loaded_measurements` lays the
same moves out again with the loads a plan added after chaining.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.kinematics.forward_kinematics import fk
from optcal.planners.session.branch_margin import branch_margin
from optcal.planners.session.elbow_states import elbow_table
from optcal.planners.session.runnable_session import RunnableSession, SessionError
from optcal.planners.session.session_arm import SessionArm
from optcal.planners.session.session_settings import SessionSettings
from optcal.planners.session.split_checks import timed_split
from optcal.planners.session.timed_move import SessionMotion, TimedMove, Waypoints
from optcal.planners.session.transition_check import TransitionCheck, check_transitions

__all__ = ["assemble_session", "check_tour", "with_loaded_measurements"]


Tour = Sequence[Sequence[int]]
"""The node chains of a tour's moves (ends included)."""


def _pieces(paths: Tour) -> tuple[np.ndarray, np.ndarray]:
    pieces = [(p[m], p[m + 1]) for p in paths for m in range(len(p) - 1)]
    return np.array([p[0] for p in pieces], int), np.array([p[1] for p in pieces], int)


def check_tour(
    arm: SessionArm, q_nodes: np.ndarray, psi: np.ndarray, paths: Tour
) -> tuple[TransitionCheck, np.ndarray, np.ndarray]:
    """Check every piece of the tour's moves with the session's band: ``(verdict, from, to)`` per piece."""
    a, b = _pieces(paths)
    return check_transitions(arm, q_nodes[a], q_nodes[b], psi[a], psi[b]), a, b


def _layout(
    moves: Sequence[Sequence[tuple[TimedMove, Waypoints] | None]], dwell_s: float, loads: npt.ArrayLike
) -> dict[str, Any]:
    """The time line of timed moves (a list per move of ``(TimedMove, Waypoints)``): the arrays of a
    :class:`RunnableSession`; at the end of move m < k the robots measure pose m + 1 (``loads[m]``
    loaded measurements after the unloaded one), standing ``dwell_s`` per measurement."""
    k = len(moves) - 1
    loads = np.asarray(loads, int)
    rows: dict[str, list[np.ndarray]] = {n: [] for n in ("t", "q", "qd", "qdd", "qa", "measure", "load")}
    starts: list[float] = []
    pieces: list[TimedMove] = []
    ways: list[Waypoints] = []
    move_t = np.zeros(k + 1)
    clock = 0.0
    for m, move in enumerate(moves):
        for entry in move:
            if entry is None:
                raise SessionError("an infeasible move reached the time line (a bug: please report)")
            timed, w = entry
            starts.append(clock)
            pieces.append(timed)
            ways.append(w)
            for name, v in (("t", clock + w.t_s), ("q", w.q_leg_rad), ("qd", w.qd_leg_rad_s),
                            ("qdd", w.qdd_leg_rad_s2), ("qa", w.q_arm_rad)):
                rows[name].append(v)
            rows["measure"].append(np.zeros(w.s.size, int))
            rows["load"].append(np.zeros(w.s.size, int))
            clock += timed.duration_s
            move_t[m] += timed.duration_s
        if m == k:
            continue
        rows["measure"][-1][-1] = m + 1
        for lo in range(1, int(loads[m]) + 1):  # the loaded measurements: the same joints, one dwell later each
            clock += dwell_s
            for name in ("q", "qa"):
                rows[name].append(rows[name][-1][-1:])
            for name in ("qd", "qdd"):
                rows[name].append(np.zeros((1, rows["q"][-1].shape[1])))
            rows["t"].append(np.array([clock]))
            rows["measure"].append(np.array([m + 1]))
            rows["load"].append(np.array([lo]))
        clock += dwell_s
    cat = {n: np.concatenate(v) for n, v in rows.items()}
    return {
        "t_s": cat["t"],
        "waypoint_q_rad": cat["q"],
        "waypoint_qd_rad_s": cat["qd"],
        "waypoint_qdd_rad_s2": cat["qdd"],
        "waypoint_q_measurer_rad": cat["qa"],
        "waypoint_measure": cat["measure"],
        "waypoint_load": cat["load"],
        "move_time_s": move_t,
        "_motion": (np.array(starts), tuple(pieces), tuple(ways), clock),
    }


def _elbow_room(arm: SessionArm, q_poses: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """(k, 2) how far the elbow may turn below / above the planned angle at each pose [rad]."""
    table = elbow_table(dataclasses.replace(arm, band_rad=0.0), q_poses)
    cell = np.argmin(np.abs(np.angle(np.exp(1j * (table.psi_rad[None] - psi[:, None])))), axis=1)
    return np.array([table.free_range_rad(i, int(c)) for i, c in enumerate(cell)])


TimedPieces = list[tuple[TimedMove, Waypoints] | None]


def _per_move(
    v: TransitionCheck, timed: TimedPieces, paths: Tour
) -> tuple[list[TimedPieces], list[float], list[float], list[float]]:
    """Each move's timed pieces, least clearance [m], least measurer margin [rad] and speed-only time [s]."""
    moves: list[TimedPieces] = []
    clear: list[float] = []
    margin: list[float] = []
    speed_only: list[float] = []
    piece = 0
    assert v.speed_only_s is not None  # check_transitions sets it
    for p in paths:
        n = len(p) - 1
        moves.append(timed[piece : piece + n])
        clear.append(float(v.min_clearance_m[piece : piece + n].min()))
        margin.append(float(v.min_margin_rad[piece : piece + n].min()))
        speed_only.append(float(v.speed_only_s[piece : piece + n].sum()))
        piece += n
    return moves, clear, margin, speed_only


def assemble_session(
    arm: SessionArm,
    settings: SessionSettings,
    q_nodes: np.ndarray,
    psi: np.ndarray,
    order: npt.ArrayLike,
    paths: Tour,
    labels: Sequence[object] = (),
    end: int | None = None,
    **extra: Any,
) -> RunnableSession:
    """The :class:`RunnableSession` of a tour: ``order`` (k,) into nodes 1..k (without the end node),
    ``paths`` the k + 1 node chains of its moves, ``labels`` the poses' labels (k,) in that order,
    ``end`` the end node when the session does not return home. Every piece is re-checked over the
    elbow band (a failure is a bug of the caller: the tour was checked before)."""
    setup = arm.setup
    pa, pb = _pieces(paths)
    v, timed = timed_split(arm, q_nodes[pa], q_nodes[pb], psi[pa], psi[pb])  # checked and timed on every core
    if not v.ok.all():
        t = int(np.flatnonzero(~v.ok)[0])
        raise SessionError(f"move {pa[t]} -> {pb[t]} failed on recheck: {v.words(t)} (a bug: please report)")
    moves, move_c, move_m, speed_only = _per_move(v, timed, paths)
    k = len(np.asarray(order))
    layout = _layout(moves, settings.dwell_s, np.zeros(k, int))
    starts, pieces, ways, total = layout.pop("_motion")
    margin = branch_margin(arm, layout["t_s"], layout["waypoint_q_rad"], layout["waypoint_q_measurer_rad"])
    sel = np.asarray(order, int) + 1
    pose_id = {0: 0, **{int(node): i + 1 for i, node in enumerate(sel)}}  # 0 home, 1..k the poses, k + 1 the end
    if end is not None:
        pose_id[int(end)] = k + 1
    q_arm_nodes = arm.solve(q_nodes, psi)
    home = q_nodes[0]
    via_nodes: list[int] = []
    via_after: list[int] = []
    for m, p in enumerate(paths):
        for node in p[1:-1]:
            via_nodes.append(node)
            via_after.append(m)
    return RunnableSession(
        limb_joint_names=tuple(setup.chain.joint_names),
        measurer_joint_names=tuple(setup.planning_measurer().joint_names),
        branch=arm.branch,
        home_rad=home,
        measurer_start_rad=q_arm_nodes[0],
        T_world_tool_home=(setup.planning_frames()[0] @ fk(setup.chain, home[None]) @ setup.planning_frames()[1])[0],
        q_rad=q_nodes[sel],
        q_measurer_rad=q_arm_nodes[sel],
        move_from=np.array([pose_id.get(p[0], 0) for p in paths], int),
        move_to=np.array([pose_id.get(p[-1], 0) for p in paths], int),
        move_min_clearance_m=np.array(move_c),
        move_min_margin_rad=np.array(move_m),
        move_n_via=np.array([len(p) - 2 for p in paths], int),
        dwell_s=settings.dwell_s,
        speed_fraction=settings.speed_fraction,
        resolution_rad=settings.resolution_rad,
        move_speed_only_s=np.array(speed_only),
        acceleration_fraction=settings.acceleration_fraction,
        elbow_band_rad=arm.band_rad,
        pose_labels=tuple(str(x) for x in labels),
        pose_elbow_rad=psi[sel],
        pose_elbow_room_rad=_elbow_room(arm, q_nodes[sel], psi[sel]),
        via_q_rad=q_nodes[np.array(via_nodes, int)].reshape(-1, q_nodes.shape[1]),
        via_after=np.array(via_after, int),
        via_q_measurer_rad=q_arm_nodes[np.array(via_nodes, int)].reshape(-1, 7),
        end_rad=None if end is None else q_nodes[end],
        motion=SessionMotion(arm, starts, pieces, total, ways),
        pose_loads=np.zeros(k, int),
        branch_margin=margin,
        **layout,
        **extra,
    )


def with_loaded_measurements(session: RunnableSession, loads_per_pose: npt.ArrayLike) -> RunnableSession:
    """The same session with ``loads_per_pose[i]`` (k,) loaded measurements at pose i after its
    unloaded one (the robots stand one more dwell each; the moves are the same, later)."""
    loads = np.asarray(loads_per_pose, int)
    motion = session.motion
    if motion is None:
        raise SessionError("the session has no timed moves to lay the loads out on (a bug: please report)")
    moves: list[list[tuple[TimedMove, Waypoints] | None]] = []
    i = 0
    for n_via in session.move_n_via:  # the pieces of each move, in order
        n = int(n_via) + 1
        moves.append([(a, w) for a, w in zip(motion.moves[i : i + n], motion.waypoints[i : i + n], strict=True)])
        i += n
    layout = _layout(moves, session.dwell_s, loads)
    starts, timed, waypoints, total = layout.pop("_motion")
    margin = branch_margin(motion.session_arm, layout["t_s"], layout["waypoint_q_rad"],
                           layout["waypoint_q_measurer_rad"])
    return dataclasses.replace(
        session,
        pose_loads=loads,
        branch_margin=margin,
        motion=SessionMotion(motion.session_arm, starts, timed, total, waypoints),
        **layout,
    )
