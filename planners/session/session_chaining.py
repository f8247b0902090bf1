"""Chain a design into a runnable session: one measurer branch, home, repairs, the order of least time.

1. **Branch.** The measurer cannot change IK branch on the way, so one branch
   (shoulder, elbow, wrist signs) serves the whole session: the one on which
   most poses (and home) are feasible, most joint margin breaking ties. At each
   pose the elbow angle with the most margin (limits and clearance kept) is the
   pose's state (:func:`optcal.planners.session.transition_check.pose_states`).
2. **Home.** ``[plan] home_deg`` (inside the limb's limits and the shared
   workspace, else a :class:`~optcal.errors.SetupError`); without it, the
   feasible candidate nearest the centre of the joint box (planning) or the
   list's first pose (checking).
3. **Moves.** Every pair of nodes (home and the poses) is checked once
   (moves are reversible: the same path backwards), vectorised
   (:func:`optcal.planners.session.transition_check.check_transitions`).
4. **Order** of least estimated time over feasible moves, via home where a direct
   move fails (:func:`optcal.planners.session.session_order.session_order`).
5. **Repair.** A pose infeasible on the branch, or one that no feasible tour can
   visit, is swapped for the pool candidate that keeps the most log det among
   those that chain (rank-one updates); the D-efficiency before and after is
   reported.
"""

from __future__ import annotations

import time

import numpy as np

from optcal.errors import SetupError
from optcal.files.setup_file import Setup
from optcal.files.units import rad_to_deg
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.design.design_bound import d_efficiency
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.reachability.spherical_arm_ik import SphericalArm
from optcal.planners.session.runnable_session import RunnableSession, SessionError
from optcal.planners.session.session_order import _path, session_order, shortest_moves
from optcal.planners.session.session_settings import SessionSettings, parse_session
from optcal.planners.session.transition_check import (
    TRANSITION_REASONS,
    SessionArm,
    check_transitions,
    pose_states,
)

__all__ = ["chain_design", "check_session", "session_settings_of"]

_SWAP_CANDIDATES = 48  # pool candidates (best log det first) tried per swap
_HOME_CANDIDATES = 64  # pool candidates (nearest the centre first) tried as home
_VIA_CANDIDATES = 6  # pool candidates (nearest the gap's midpoint first) tried as a via-pose
_BRANCH_RESOLUTION_RAD = np.deg2rad(5.0)  # the coarse check that ranks the branches


def session_settings_of(setup: Setup) -> SessionSettings:
    """The setup's ``[session]`` table, parsed."""
    if setup.measurer is None:
        raise SetupError(f'{setup.path}: a session needs a measurer (e.g. measurer = "iiwa14")')
    return parse_session(setup.raw.get("session"), setup.chain, setup.measurer, setup.path)


def _closed_form(setup: Setup) -> SphericalArm:
    from optcal.errors import ModelError

    try:
        return SphericalArm.from_chain(setup.measurer)
    except ModelError as err:
        raise SetupError(
            f"{setup.path}: the session check tracks the measurer's closed-form IK, which this measurer "
            f"does not have ({err}); use a spherical-shoulder, spherical-wrist arm such as iiwa14, or plan "
            "the poses alone (optcal plan --no-session)"
        ) from None


def _arm(setup: Setup, settings: SessionSettings, branch: int) -> SessionArm:
    return SessionArm(
        setup, _closed_form(setup), branch, settings.resolution_rad, settings.usable_speed_rad_s
    )


def _check_home(setup: Setup, home_rad) -> np.ndarray | None:
    if home_rad is None:
        return None
    h = np.asarray(home_rad, dtype=float)
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    out = np.flatnonzero((h < lo - 1e-12) | (h > hi + 1e-12))
    if out.size:
        j = int(out[0])
        name = setup.chain.joint_names[j]
        raise SetupError(
            f"{setup.path}: [plan] home_deg.{name} = {rad_to_deg(h[j]):g} is outside the joint limits "
            f"[{rad_to_deg(lo[j]):g}, {rad_to_deg(hi[j]):g}] deg; give a home pose inside them"
        )
    return h


def _branch(setup: Setup, settings: SessionSettings, q_nodes: np.ndarray, must: np.ndarray, moves=None):
    """The measurer branch for the session, and its states at the nodes (psi, q_arm, why).

    The branch keeps every ``must`` node feasible, then links the most nodes by feasible moves
    (the largest connected group, checked at a coarse resolution: a cheap proxy; or, given
    ``moves`` = (from, to) node arrays of a fixed order, the most of those moves feasible), then
    has the most feasible nodes and the most joint margin.
    """
    best = None
    lo, hi = setup.measurer.lower_rad, setup.measurer.upper_rad
    for b in range(8):
        arm = _arm(setup, settings, b)
        psi, q_arm, why = pose_states(arm, q_nodes)
        ok = why == "ok"
        if not ok[must].all() or ok.sum() < 2:
            key = (False, 0, int(ok.sum()), 0.0)
        elif moves is not None:
            a, c = moves
            v = check_transitions(arm, q_nodes[a], q_nodes[c], psi[a], psi[c])
            margin = np.min(np.minimum(q_arm[ok] - lo, hi - q_arm[ok]), axis=1)
            key = (True, int(v.ok.sum()), int(ok.sum()), float(np.sum(margin)))
        else:
            coarse = SessionArm(setup, arm.arm, b, _BRANCH_RESOLUTION_RAD, arm.speed_rad_s)
            rows = np.flatnonzero(ok)
            D, _ = _moves(coarse, q_nodes[rows], psi[rows])
            label = _components(np.isfinite(D))
            if must.size:
                group = int(np.sum(label == label[np.flatnonzero(rows == must[0])[0]]))
            else:
                group = int(np.bincount(np.unique(label, return_inverse=True)[1]).max())
            margin = np.min(np.minimum(q_arm[rows] - lo, hi - q_arm[rows]), axis=1)
            key = (True, group, int(ok.sum()), float(np.sum(margin)))
        if best is None or key > best[0]:
            best = (key, arm, psi, q_arm, why)
    return best[1:]


def _moves(arm: SessionArm, q_nodes: np.ndarray, psi: np.ndarray):
    """All moves between N nodes: duration (N, N) [s] (inf: infeasible) and the verdict of each pair."""
    N = q_nodes.shape[0]
    i, j = np.triu_indices(N, 1)
    v = check_transitions(arm, q_nodes[i], q_nodes[j], psi[i], psi[j])
    D = np.full((N, N), np.inf)
    D[i, j] = D[j, i] = v.duration_s
    np.fill_diagonal(D, 0.0)
    return D, (i, j, v)


def _pair_words(v, t: int) -> str:
    return f"{v.words(t)} at {100 * v.fail_fraction[t]:.0f} % of the move"


def _assemble(
    arm: SessionArm, settings: SessionSettings, q_nodes, psi, order, paths, **extra
) -> RunnableSession:
    """Waypoints and times of the tour home -> order -> home (``order`` into nodes 1..k; ``paths``:
    the node chain of each move, via-poses included)."""
    setup = arm.setup
    pieces = [(p[m], p[m + 1]) for p in paths for m in range(len(p) - 1)]
    pa, pb = np.array([p[0] for p in pieces]), np.array([p[1] for p in pieces])
    v, ways = check_transitions(arm, q_nodes[pa], q_nodes[pb], psi[pa], psi[pb], keep=True)
    if not v.ok.all():  # the order's moves were checked before: a failure here is a bug
        t = int(np.flatnonzero(~v.ok)[0])
        raise SessionError(f"move {pa[t]} -> {pb[t]} failed on recheck: {v.words(t)} (a bug: please report)")
    n_moves = len(paths)
    t_s, q_leg, q_meas, measure = [], [], [], []
    clock = 0.0
    move_t, move_c, move_m = np.zeros(n_moves), np.full(n_moves, np.inf), np.full(n_moves, np.inf)
    piece = 0
    for m, p in enumerate(paths):
        for _ in range(len(p) - 1):
            w = ways[piece]
            t_s.append(clock + w.t_s)
            q_leg.append(w.q_leg_rad)
            q_meas.append(w.q_arm_rad)
            measure.append(np.zeros(w.s.size, int))
            clock += w.t_s[-1]
            move_t[m] += w.t_s[-1]
            move_c[m] = min(move_c[m], v.min_clearance_m[piece])
            move_m[m] = min(move_m[m], v.min_margin_rad[piece])
            piece += 1
        if m < n_moves - 1:  # arrival at a pose: measure, then stand for the dwell
            measure[-1][-1] = m + 1
            clock += settings.dwell_s
    k = len(order)
    sel = np.asarray(order, int) + 1
    q_arm_nodes = arm.solve(q_nodes, psi)
    home = q_nodes[0]
    return RunnableSession(
        limb_joint_names=tuple(setup.chain.joint_names),
        measurer_joint_names=tuple(setup.measurer.joint_names),
        branch=arm.branch,
        home_rad=home,
        measurer_start_rad=q_arm_nodes[0],
        T_world_tool_home=(setup.base.T_nominal @ fk(setup.chain, home[None]) @ setup.tool.T_nominal)[0],
        q_rad=q_nodes[sel],
        q_measurer_rad=q_arm_nodes[sel],
        move_from=np.arange(k + 1),
        move_to=np.concatenate([np.arange(1, k + 1), [0]]),
        move_time_s=move_t,
        move_min_clearance_m=move_c,
        move_min_margin_rad=move_m,
        move_n_via=np.array([len(p) - 2 for p in paths], int),
        t_s=np.concatenate(t_s),
        waypoint_q_rad=np.concatenate(q_leg),
        waypoint_q_measurer_rad=np.concatenate(q_meas),
        waypoint_measure=np.concatenate(measure),
        dwell_s=settings.dwell_s,
        speed_fraction=settings.speed_fraction,
        resolution_rad=settings.resolution_rad,
        **extra,
    )


def check_session(
    setup: Setup, q_rad, home_rad=None, settings: SessionSettings | None = None
) -> RunnableSession:
    """Check a given order of poses (k, n) [rad] as a session from home back to home.

    Raises :class:`SessionError` naming the first infeasible move, why, and the nearest fix.
    """
    settings = session_settings_of(setup) if settings is None else settings
    q = np.atleast_2d(np.asarray(q_rad, dtype=float))
    home = _check_home(setup, home_rad if home_rad is not None else plan_settings(setup).home_rad)
    home = q[0] if home is None else home
    nodes = np.vstack([home[None], q])
    t0 = time.perf_counter()
    path = np.arange(nodes.shape[0] + 1) % nodes.shape[0]
    arm, psi, _, why = _branch(setup, settings, nodes, np.array([0]), moves=(path[:-1], path[1:]))
    if why[0] != "ok":
        raise SetupError(
            f"{setup.path}: the home pose is outside the shared workspace ({TRANSITION_REASONS[why[0]]}); "
            "set [plan] home_deg to a feasible pose, e.g. one of the list"
        )
    bad = np.flatnonzero(why != "ok")
    if bad.size:
        p = int(bad[0])
        raise SessionError(
            f"pose {p} cannot be measured on the measurer's branch of this session "
            f"({TRANSITION_REASONS[why[p]]}); nearest fix: drop or replace pose {p}"
        )
    a, b = path[:-1], path[1:]
    v = check_transitions(arm, nodes[a], nodes[b], psi[a], psi[b])
    if not v.ok.all():
        t = int(np.flatnonzero(~v.ok)[0])
        raise SessionError(
            f"move {_node(a[t])} -> {_node(b[t])}: {_pair_words(v, t)}; nearest fix: "
            + _nearest_fix(arm, nodes, psi, int(a[t]), int(b[t]))
        )
    order = np.arange(q.shape[0])
    return _assemble(
        arm,
        settings,
        nodes,
        psi,
        order,
        tuple((int(i), int(j)) for i, j in zip(a, b, strict=True)),
        transitions_checked=int(v.ok.size),
        check_seconds=time.perf_counter() - t0,
    )


def _node(i: int) -> str:
    return "home" if i == 0 else f"pose {i}"


def _nearest_fix(arm: SessionArm, nodes, psi, a: int, b: int) -> str:
    """What to change so that the session can run: a via-pose, another order, or a dropped pose."""
    D, _ = _moves(arm, nodes, psi)
    E, nxt = shortest_moves(D)
    if np.isfinite(E[a, b]):
        chain = " -> ".join(_node(int(n)) for n in _path(nxt, a, b))
        return f"pass the other poses as via-poses: {chain}"
    tour = session_order(D)
    if tour.feasible:
        return "reorder the poses as " + ", ".join(str(i + 1) for i in tour.order) + " (feasible)"
    degree = np.isfinite(D).sum(axis=1) - 1
    worst = int(np.argmin(np.where(np.arange(len(nodes)) == 0, np.inf, degree)))
    return f"drop or replace {_node(worst)} (it chains to {degree[worst]} of the other poses)"


def _components(adjacent: np.ndarray) -> np.ndarray:
    """Connected component label (N,) of each node of a boolean adjacency matrix (N, N)."""
    N = adjacent.shape[0]
    label = np.full(N, -1)
    for start in range(N):
        if label[start] >= 0:
            continue
        label[start] = start
        frontier = [start]
        while frontier:
            nxt = np.flatnonzero(adjacent[frontier].any(axis=0) & (label < 0))
            label[nxt] = start
            frontier = list(nxt)
    return label


def _replace_row(arm: SessionArm, Q, P, D, i: int, q_new, psi_new):
    """D with node i's moves recomputed for its new pose."""
    Q, P, D = Q.copy(), P.copy(), D.copy()
    Q[i], P[i] = q_new, psi_new
    others = np.delete(np.arange(Q.shape[0]), i)
    v = check_transitions(
        arm, np.repeat(Q[i][None], others.size, 0), Q[others], np.full(others.size, P[i]), P[others]
    )
    D[i, others] = D[others, i] = v.duration_s
    return D


def _add_via(arm: SessionArm, q_pool, Q, P, D, A, B, exclude: set):
    """A pool pose linking node sets A and B by feasible moves: ``((row, psi, moves checked), D)``.

    Candidates: the pool poses nearest the midpoint of the closest pair (a in A, b in B); the
    one with the quickest link wins. ``row`` is None when none links them.
    """
    gap = np.abs(Q[A][:, None] - Q[B][None]).max(axis=2)
    x, y = np.unravel_index(np.argmin(gap), gap.shape)
    mid = 0.5 * (Q[A[x]] + Q[B[y]])
    near = [int(r) for r in np.argsort(np.abs(q_pool - mid).max(axis=1)) if int(r) not in exclude][
        :_VIA_CANDIDATES
    ]
    c_psi, _, c_why = pose_states(arm, q_pool[near])
    good = np.flatnonzero(c_why == "ok")
    if good.size == 0:
        return (None, None, 0), D
    N = Q.shape[0]
    ci = np.repeat(good, N)
    nj = np.tile(np.arange(N), good.size)
    v = check_transitions(arm, q_pool[np.array(near)[ci]], Q[nj], c_psi[ci], P[nj])
    T = v.duration_s.reshape(good.size, N)
    link = T[:, A].min(axis=1) + T[:, B].min(axis=1)
    best = int(np.argmin(link))
    if not np.isfinite(link[best]):
        return (None, None, ci.size), D
    D2 = np.full((N + 1, N + 1), np.inf)
    D2[:N, :N] = D
    D2[N, :N] = D2[:N, N] = T[best]
    D2[N, N] = 0.0
    return (near[good[best]], float(c_psi[good[best]]), ci.size), D2


def _logdet(F: np.ndarray) -> float:
    sign, val = np.linalg.slogdet(F)
    return float(val) if sign > 0 else float("-inf")


def _swap_ranking(blocks, F0, design: list, drop: int) -> np.ndarray:
    """Pool rows by log det of the design with ``design[drop]`` replaced by each (best first)."""
    keep = [p for i, p in enumerate(design) if i != drop]
    B = blocks[keep].reshape(-1, blocks.shape[2])
    F = F0 + B.T @ B
    C = np.linalg.inv(F)
    S = np.eye(blocks.shape[1]) + blocks @ C @ np.swapaxes(blocks, 1, 2)
    gain = np.linalg.slogdet(S)[1]
    gain[design] = -np.inf
    return np.argsort(-gain)


def chain_design(
    setup: Setup,
    q_pool_rad,
    blocks,
    F0,
    picked,
    bound,
    n_params: int,
    settings: SessionSettings | None = None,
    start_rad=None,
):
    """Chain the design ``picked`` (k,) (rows of the feasible pool ``q_pool_rad`` (N, n) with
    information blocks (N, r, m) and prior information F0 (m, m)) into a session.

    ``start_rad`` (n,): where the session starts and ends instead of ``[plan] home_deg``
    (e.g. the last pose already measured); a SetupError when the measurer cannot follow there.

    Returns ``(session, rows)``: the :class:`RunnableSession` and the pool rows (k,) of its
    poses in measuring order (some may be swaps). Raises :class:`SessionError` naming the move
    and the reason when no chainable order exists.
    """
    settings = session_settings_of(setup) if settings is None else settings
    t0 = time.perf_counter()
    q_pool = np.asarray(q_pool_rad, dtype=float)
    design = [int(p) for p in picked]
    home = _check_home(setup, plan_settings(setup).home_rad if start_rad is None else start_rad)
    checked = 0

    def eff(rows):
        B = blocks[rows].reshape(-1, blocks.shape[2])
        return float(d_efficiency(_logdet(F0 + B.T @ B), bound, n_params))

    eff_selected = eff(design)
    nodes = q_pool[design] if home is None else np.vstack([home[None], q_pool[design]])
    arm, psi, _, why = _branch(
        setup, settings, nodes, np.array([0]) if home is not None else np.array([], int)
    )
    if home is None:
        centre = 0.5 * (setup.chain.lower_rad + setup.chain.upper_rad)
        near = np.argsort(np.abs(q_pool - centre).max(axis=1))[:_HOME_CANDIDATES]
        h_psi, _, h_why = pose_states(arm, q_pool[near])
        ok = np.flatnonzero(h_why == "ok")
        if ok.size == 0:
            raise SetupError(
                f"{setup.path}: no candidate near the centre of the joint box is feasible on the measurer's "
                "branch; set [plan] home_deg to a pose in the shared workspace"
            )
        home = q_pool[near[ok[0]]]
        psi = np.concatenate([[h_psi[ok[0]]], psi])
        why = np.concatenate([["ok"], why])
    elif why[0] != "ok":
        raise SetupError(
            f"{setup.path}: [plan] home_deg is outside the shared workspace ({TRANSITION_REASONS[why[0]]}); "
            "set it to a pose the measurer can follow (e.g. the first pose of plan.csv)"
        )
    swaps = []

    removed: set = set()

    def swap(i: int, reason: str, reach=None) -> None:
        """Replace design pose i (node i + 1) by the best-ranked candidate with two feasible moves
        (at least one into the nodes ``reach``, when given)."""
        nonlocal checked
        removed.add(design[i])
        ranked = [r for r in _swap_ranking(blocks, F0, design, i) if int(r) not in removed][:_SWAP_CANDIDATES]
        ranked = np.array(ranked, int)
        c_psi, _, c_why = pose_states(arm, q_pool[ranked])
        for r in np.flatnonzero(c_why == "ok"):
            others = np.delete(np.arange(len(design) + 1), i + 1)
            v = check_transitions(
                arm,
                np.repeat(q_pool[ranked[r]][None], others.size, 0),
                q_all()[others],
                np.full(others.size, c_psi[r]),
                psi[others],
            )
            checked += others.size
            linked = reach is None or bool(np.any(v.ok & np.isin(others, reach)))
            if v.ok.sum() >= 2 and linked:
                design[i] = int(ranked[r])
                psi[i + 1] = c_psi[r]
                swaps.append((i + 1, reason))
                return
        raise SessionError(
            f"pose {i + 1} of the design: {reason}, and none of the {ranked.size} best alternatives in the "
            "pool chains to the others; nearest fix: plan fewer poses or widen the shared workspace "
            "([plan] clearance_mm, measurer_margin_deg)"
        )

    def q_all():
        return np.vstack([home[None], q_pool[design]])

    for i in np.flatnonzero(why[1:] != "ok"):
        swap(int(i), f"not feasible on the session's measurer branch ({TRANSITION_REASONS[why[i + 1]]})")
    vias: list = []
    via_psi: list = []
    D, (pi, _pj, _v) = _moves(arm, q_all(), psi)
    checked += pi.size
    for _ in range(3 * len(design) + 3):
        n_req = len(design) + 1
        Q = np.vstack([q_all(), q_pool[vias].reshape(-1, q_pool.shape[1])])
        P = np.concatenate([psi, via_psi])
        tour = session_order(D, n_req)
        if tour.feasible:
            break
        a, b = tour.infeasible[0]
        comp = _components(np.isfinite(D))
        A, B = np.flatnonzero(comp == comp[a]), np.flatnonzero(comp == comp[b])
        found, D = _add_via(arm, q_pool, Q, P, D, A, B, exclude=set(design) | set(vias))
        checked += found[2]
        if found[0] is not None:
            vias.append(found[0])
            via_psi.append(found[1])
            continue
        if 0 in A:
            small, main = b, A
        elif 0 in B:
            small, main = a, B
        else:
            small, main = (a, B) if np.sum(A < n_req) <= np.sum(B < n_req) else (b, A)
        swap(
            int(small) - 1,
            f"no feasible chain of moves reaches it from {_node(b if small == a else a)}",
            reach=main[main < n_req],
        )
        D = _replace_row(arm, Q, P, D, int(small), q_pool[design[int(small) - 1]], psi[int(small)])
        checked += D.shape[0] - 1
    else:
        a, b = tour.infeasible[0]
        raise SessionError(
            f"no chainable order: move {_node(a)} -> {_node(b)} is infeasible; nearest fix: plan fewer poses"
        )
    Q = np.vstack([q_all(), q_pool[vias].reshape(-1, q_pool.shape[1])])
    P = np.concatenate([psi, via_psi])
    rows = np.array(design)[tour.order]
    session = _assemble(
        arm,
        settings,
        Q,
        P,
        tour.order,
        tour.paths,
        d_efficiency_selected=eff_selected,
        d_efficiency_session=eff(list(rows)),
        swaps=tuple(swaps),
        transitions_checked=checked,
        check_seconds=time.perf_counter() - t0,
    )
    return session, rows
