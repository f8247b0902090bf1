"""Check a given pose list as a session (``optcal plan --check``): every move, named by the list's labels.

The list is measured in its order, from home back to home: home is ``[plan]
home_deg``, else the list's first row when it is not measured (``measure`` 0:
``plan.csv`` starts with its session's home), else the first row (bolt there).
Rows with ``measure`` 0 are via-poses: passed, not measured. The measurer's
branch and its elbow angle at each pose come from the list's ``a1..a7`` where it
has them (``plan.csv``, ``next.csv``: the session they were planned in), else the
branch that makes the most of the list's moves feasible.

A move infeasible directly passes other poses of the list where a chain of
feasible moves links them (the session then shows them as via-poses), as the
planner's moves do. The check states, naming every pose by its label: a pose
outside the limb's limits (the joint, the value, the limit) before anything
else; every move that nothing links and why (then no order of the same poses
runs either: they fall apart into groups no move links, and it names the pose
to drop). When moves have to pass other poses, it offers the order of least
time of the same poses (``reorder`` returns that session instead, with a
warning).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.files.setup_file import Setup
from optcal.files.units import rad_to_deg
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.session.chain_limits import check_home, widen_hint
from optcal.planners.session.elbow_states import elbow_table
from optcal.planners.session.move_graph import move_times
from optcal.planners.session.runnable_session import RunnableSession, SessionError
from optcal.planners.session.session_arm import SessionArm, branch_of, closed_form
from optcal.planners.session.session_assembly import assemble_session, check_tour
from optcal.planners.session.session_branch import choose_branch
from optcal.planners.session.session_order import SessionOrder, session_order, shortest_moves, shortest_path
from optcal.planners.session.session_settings import SessionSettings, session_settings_of
from optcal.planners.session.transition_check import TRANSITION_REASONS

__all__ = ["check_session", "limits_errors"]

_MAX_LISTED = 12  # infeasible moves named in one message


def limits_errors(setup: Setup, q_rad: np.ndarray, labels: Sequence[str]) -> list[str]:
    """One line per joint value of the list outside the limb's limits: the pose, the joint, the value, the limit."""
    chain = setup.chain
    lo, hi = chain.lower_rad, chain.upper_rad
    out = []
    for r, c in np.argwhere((q_rad < lo - 1e-9) | (q_rad > hi + 1e-9)):
        scale = rad_to_deg if not chain.prismatic[c] else _mm
        unit = "mm" if chain.prismatic[c] else "deg"
        out.append(
            f"pose '{labels[r]}': {chain.joint_names[c]} = {scale(q_rad[r, c]):.4g} {unit} is outside the limb's "
            f"limits [{scale(lo[c]):.4g}, {scale(hi[c]):.4g}] {unit}"
        )
    return out


def _mm(v: float) -> float:
    return 1e3 * v


def _elbows(arm: SessionArm, q_nodes: np.ndarray, psi: np.ndarray, q_measurer: np.ndarray | None) -> np.ndarray:
    """Elbow angles from the list's a1..a7 where they are usable over the band, else the planner's."""
    if q_measurer is None:
        return psi
    psi = psi.copy()
    given = np.flatnonzero(np.all(np.isfinite(q_measurer), axis=1))
    if given.size == 0:
        return psi
    listed = arm.arm.arm_angle(q_measurer[given])
    table = elbow_table(arm, q_nodes[given])
    cell = np.argmin(np.abs(np.angle(np.exp(1j * (table.psi_rad[None] - listed[:, None])))), axis=1)
    usable = table.reason[np.arange(given.size), cell] == "ok"
    psi[given[usable]] = listed[usable]
    return psi


def _paths(measured: np.ndarray) -> tuple[np.ndarray, tuple[tuple[int, ...], ...]]:
    """Nodes 0 (home), 1..N (the rows): the measured nodes in order and each move's chain of nodes."""
    stops = [0, *[int(i) + 1 for i in np.flatnonzero(measured)], 0]
    paths: list[tuple[int, ...]] = []
    nodes = np.arange(1, measured.size + 1)
    for a, b in itertools.pairwise(stops):
        lo = a if a > 0 else 0
        hi = b if b > 0 else measured.size + 1
        vias = [int(n) for n in nodes[(nodes > lo) & (nodes < hi)]]
        paths.append((a, *vias, b))
    return np.array(stops[1:-1]) - 1, tuple(paths)


Path = tuple[int, ...]
Pair = tuple[int, int]


def _routed(paths: Sequence[Path], failing: set[Pair], D: np.ndarray) -> tuple[tuple[Path, ...], set[Pair]]:
    """The moves' node chains with each failing piece replaced by the quickest chain of feasible moves
    through other nodes of the list (shortest paths over ``D``), and the pieces no chain links."""
    E, nxt = shortest_moves(D)
    out: list[Path] = []
    bad: set[Pair] = set()
    for p in paths:
        chain = [p[0]]
        for x, y in itertools.pairwise(p):
            if (x, y) in failing and np.isfinite(E[x, y]):
                chain += list(shortest_path(nxt, x, y)[1:])
            else:
                bad |= {(x, y)} & failing
                chain.append(y)
        out.append(tuple(chain))
    return tuple(out), bad


Proposal = tuple[np.ndarray, SessionOrder]
"""``(kept nodes, tour)``: a feasible order of the same measured poses."""


def _proposal(
    band_arm: SessionArm,
    nodes: np.ndarray,
    psi: np.ndarray,
    measured: np.ndarray,
    labels: Sequence[str],
    D_all: np.ndarray | None,
    start: str = "home",
) -> tuple[str, Proposal | None]:
    """A feasible order of the same measured poses (words, and the tour) or the pose to drop."""
    keep = np.concatenate([[0], np.flatnonzero(measured) + 1])
    D = D_all[np.ix_(keep, keep)] if D_all is not None else move_times(band_arm, nodes[keep], psi[keep])[0]
    tour = session_order(D)
    if tour.feasible:

        def name(node: int) -> str:
            return start if node == 0 else labels[keep[node] - 1]

        steps = [name(0)]
        for p in tour.paths:
            steps += [f"({name(n)})" for n in p[1:-1]] + [name(p[-1])]
        return (
            f"a feasible order of the same poses: {' -> '.join(steps)} (passing the ones in brackets; "
            "--reorder writes it)",
            (keep, tour),
        )
    degree = np.isfinite(D).sum(axis=1) - 1
    worst = 1 + int(np.argmin(degree[1:]))
    return (
        f"no order of these poses is runnable: drop or replace pose '{labels[keep[worst] - 1]}' (it chains to "
        f"{degree[worst]} of the other poses), or {widen_hint(band_arm.setup)}",
        None,
    )


def _list_states(
    setup: Setup,
    settings: SessionSettings,
    nodes: np.ndarray,
    paths: Sequence[Path],
    a: np.ndarray | None,
    start: tuple[str, str],
) -> tuple[SessionArm, np.ndarray, np.ndarray]:
    """``(arm, psi, why)``: the branch (from the list's a1..a7 when it has them) and the nodes' elbows;
    ``start``: what node 0 is, in words, and the fix when the measurer cannot follow there."""
    pa = np.array([p[m] for p in paths for m in range(len(p) - 1)])
    pb = np.array([p[m + 1] for p in paths for m in range(len(p) - 1)])
    given = np.zeros(0, int) if a is None else np.flatnonzero(np.all(np.isfinite(a), axis=1))
    branches = range(8) if a is None or given.size == 0 else [branch_of(closed_form(setup), a[given[0]])[0]]
    arm, psi, _, why = choose_branch(setup, settings, nodes, np.array([0]), moves=(pa, pb), branches=branches)
    psi = _elbows(arm, nodes, psi, None if a is None else np.vstack([np.full((1, 7), np.nan), a]))
    if why[0] != "ok":
        raise SessionError(f"{start[0]} is outside the shared workspace ({TRANSITION_REASONS[why[0]]}); {start[1]}")
    return arm, psi, why


def _list_moves(
    arm: SessionArm, nodes: np.ndarray, psi: np.ndarray, paths: Sequence[Path], name: Sequence[str]
) -> tuple[tuple[Path, ...], list[str], list[str], np.ndarray | None]:
    """``(paths, problems, routed, D)``: the list's moves checked, routed through its other poses where a
    direct move fails; the moves no chain links, in words; those routed; the move graph (or None)."""
    v, pa, pb = check_tour(arm, nodes, psi, paths)
    if v.ok.all():
        return tuple(paths), [], [], None
    D, _ = move_times(arm, nodes, psi)
    failing = {(int(pa[t]), int(pb[t])) for t in np.flatnonzero(~v.ok)}
    paths, bad = _routed(paths, failing, D)
    problems = [
        f"move {name[x]} -> {name[y]}: {v.words(t)} at {100 * v.fail_fraction[t]:.0f} % of the move, and no "
        "chain of the list's other poses links them"
        for t, (x, y) in enumerate(zip(pa, pb, strict=True))
        if (x, y) in bad
    ]
    return paths, problems, [f"{name[x]} -> {name[y]}" for x, y in sorted(failing - bad)], D


def check_session(
    setup: Setup,
    q_rad: npt.ArrayLike,
    home_rad: npt.ArrayLike | None = None,
    settings: SessionSettings | None = None,
    *,
    labels: Sequence[object] | None = None,
    measure: Sequence[object] | None = None,
    q_measurer_rad: npt.ArrayLike | None = None,
    reorder: bool = False,
) -> RunnableSession:
    """Check a given order of poses (N, n) [rad] as a session (see the module docstring).

    ``labels`` (N,): the list's pose labels (default 1..N); ``measure`` (N,): 0 for a via-pose;
    ``q_measurer_rad`` (N, 7): the list's a1..a7 (NaN rows: none). Raises :class:`SessionError`
    naming every infeasible move and the fix; when moves pass other poses on the way, ``reorder``
    returns the order of least time of the same poses instead (its ``warnings`` say so; without
    it, ``notes`` offer it).
    """
    settings = session_settings_of(setup) if settings is None else settings
    q = np.atleast_2d(np.asarray(q_rad, dtype=float))
    names = [str(x) for x in (labels if labels is not None and len(labels) else range(1, q.shape[0] + 1))]
    measured = np.ones(q.shape[0], bool) if measure is None else np.asarray(measure, bool)
    a = None if q_measurer_rad is None else np.asarray(q_measurer_rad, dtype=float)
    bad = limits_errors(setup, q, names)
    if bad:
        raise SessionError("; ".join(bad[:_MAX_LISTED]) + "; fix the list or the setup's [joints] limits_deg")
    home = check_home(setup, home_rad if home_rad is not None else plan_settings(setup).home_rad)
    start = ("the home pose", "set [plan] home_deg to a feasible pose, e.g. one of the list")
    if home is None and not measured[0]:  # plan.csv: its first row is the session's home
        start = (f"home, the list's first row '{names[0]}' (measure 0)",
                 f"replace row '{names[0]}' or set [plan] home_deg to a feasible pose")
        home, q, names, measured = q[0], q[1:], names[1:], measured[1:]
        a = None if a is None else a[1:]
    if not measured.any():
        raise SessionError("the list has no measured pose (every row has measure 0)")
    nodes = np.vstack([(q[np.argmax(measured)] if home is None else home)[None], q])
    node0 = tour0 = "home"
    if home is None:  # no home set: the session starts and ends at the list's first measured pose
        first = names[int(np.argmax(measured))]
        node0, tour0 = f"the start (pose '{first}')", f"start ('{first}')"
        start = (f"pose '{first}', the list's first measured pose, where the session starts and ends (no [plan] "
                 "home_deg is set),", f"drop or replace pose '{first}', or set [plan] home_deg to a feasible pose "
                 "to start from")
    t0 = time.perf_counter()
    order, paths = _paths(measured)
    arm, psi, why = _list_states(setup, settings, nodes, paths, a, start)
    name = [node0, *(f"pose '{x}'" for x in names)]
    problems = [f"{name[i]} cannot be measured on the measurer's branch ({TRANSITION_REASONS[why[i]]})"
                for i in np.flatnonzero(why != "ok")]
    if problems:
        raise SessionError("; ".join(problems[:_MAX_LISTED]) + f"; nearest fix: drop or replace {name[np.flatnonzero(why != 'ok')[0]]}")
    paths, problems, routed, D = _list_moves(arm, nodes, psi, paths, name)
    if problems:
        fix = _proposal(arm, nodes, psi, measured, names, D, tour0)[0]
        raise SessionError(f"{len(problems)} problem(s): " + "; ".join(problems[:_MAX_LISTED]) + f"; nearest fix: {fix}")
    extra: dict[str, Any] = {"transitions_checked": int(sum(len(p) - 1 for p in paths))}
    labels_in_order = [names[i] for i in order]
    if routed:  # runnable, passing other poses on the way: the order of least time is offered
        fix, found = _proposal(arm, nodes, psi, measured, names, D, tour0)
        note = f"{len(routed)} move(s) of the list pass other poses on the way ({', '.join(routed[:6])})"
        note += "" if found is None else f"; {fix.replace(' (passing', ', of least time (passing')}"
        extra["notes"] = (note,)
        if reorder and found is not None:
            keep, tour = found
            extra = {**extra, "notes": (), "warnings": (note.replace("--reorder writes it", "the session follows it"),)}
            labels_in_order = [names[keep[i + 1] - 1] for i in tour.order]
            nodes, psi, order, paths = nodes[keep], psi[keep], tour.order, tour.paths
    extra["check_seconds"] = time.perf_counter() - t0
    return assemble_session(arm, settings, nodes, psi, order, paths, labels=labels_in_order, **extra)
