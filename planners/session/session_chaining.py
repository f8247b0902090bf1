"""Chain a design into a runnable session: one measurer branch, home, repairs, the order of least time.

1. **Branch.** The measurer cannot change IK branch on the way, so one branch
   serves the whole session (:mod:`.session_branch`); a resumed session keeps
   the one it is bolted on. At each pose the elbow angle with the most margin
   over the elbow band is the pose's state (:mod:`.elbow_states`).
2. **Home**, where the flange is bolted to the foot and the session ends:
   ``[plan] home_deg`` (inside the limb's limits and the shared workspace, else
   a :class:`~optcal.errors.SetupError`); without it, the feasible design pose
   nearest the centre of the joint box among those of the largest group the
   feasible moves link (step 3), measured first (so ``plan.csv``'s first row is
   home, as ``plan --check`` reads a list); a resumed session starts where the
   robots stand and ends where it began.
3. **Moves.** Every pair of nodes (home and the poses) is checked once over
   the elbow band (moves are reversible: the same path backwards), vectorised
   (:mod:`.move_graph`).
4. **Order** of least estimated time over feasible moves, via home where a direct
   move fails (:func:`optcal.planners.session.session_order.session_order`); a
   resumed session's tour is also checked on the nominal model (what ``plan
   --check`` uses), and a move that fails there is taken out of the graph and
   the order searched again.
5. **Repair** (:mod:`.session_repair`): a pose infeasible on the branch is
   swapped; a pose that no feasible tour can visit gets a via-pose, another
   elbow angle, a swap, and as a last resort is dropped (a shorter session,
   its D-efficiency lost stated in a warning).
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

import optcal.forked_calls as forked_calls
from optcal.errors import SetupError
from optcal.files.setup_file import Setup
from optcal.option_words import option
from optcal.planners.design.design_bound import Bound, d_efficiency
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.session.chain_limits import check_home, widen_hint
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.move_graph import components, move_times_beside, with_node_moved
from optcal.planners.session.runnable_session import RunnableSession, SessionError
from optcal.planners.session.session_arm import SessionArm, session_arm
from optcal.planners.session.session_assembly import assemble_session, check_tour
from optcal.planners.session.session_branch import choose_branch
from optcal.planners.session.session_check import check_session
from optcal.planners.session.session_order import SessionOrder, session_order
from optcal.planners.session.session_repair import ChainState
from optcal.planners.session.session_settings import SessionSettings, session_settings_of
from optcal.planners.session.transition_check import TRANSITION_REASONS, TransitionCheck

__all__ = ["chain_design", "check_session", "session_settings_of"]  # the last two: where they were

_HOME_CANDIDATES = 64  # pool candidates (nearest the centre first) tried as home
_MAX_VIAS = 12  # via-poses a session may gain; beyond, a pose that links nothing is swapped or dropped


def _node_words(i: int, end: int | None = None) -> str:
    return "home" if i == 0 else "the end pose" if i == end else f"pose {i}"


def _home_node(
    setup: Setup, arm: SessionArm, q_pool: np.ndarray, home: np.ndarray | None
) -> tuple[np.ndarray, float]:
    """``(home, psi)``: the given home's state, or the feasible candidate nearest the joint box's centre."""
    if home is not None:
        psi, _, why = pose_states(arm, home[None])
        if why[0] != "ok":
            raise SetupError(
                f"{setup.path}: the session's start pose is outside the shared workspace on the measurer's branch "
                f"({TRANSITION_REASONS[why[0]]}); set [plan] home_deg to a pose the measurer can follow "
                "(e.g. the first pose of plan.csv)"
            )
        return home, float(psi[0])
    centre = 0.5 * (setup.chain.lower_rad + setup.chain.upper_rad)
    near = np.argsort(np.abs(q_pool - centre).max(axis=1))[:_HOME_CANDIDATES]
    h_psi, _, h_why = pose_states(arm, q_pool[near])
    ok = np.flatnonzero(h_why == "ok")
    if ok.size == 0:
        raise SetupError(
            f"{setup.path}: no candidate near the centre of the joint box is feasible on the measurer's "
            "branch; set [plan] home_deg to a pose in the shared workspace"
        )
    return q_pool[near[ok[0]]], float(h_psi[ok[0]])


def _home_in_main_group(
    setup: Setup, arm: SessionArm, Q: np.ndarray, psi: np.ndarray, D: np.ndarray, home_pose: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Bolt at a design pose of the largest group the feasible moves link (the one nearest the joint
    box's centre there): bolted in a small group, every other pose would look unreachable from home
    and be swapped or dropped. ``home_pose``: the design pose bolted at (node ``1 + home_pose``)."""
    comp = components(np.isfinite(D))
    nodes = np.arange(1, Q.shape[0])
    groups, counts = np.unique(comp[nodes], return_counts=True)
    main = groups[np.argmax(counts)]
    if comp[1 + home_pose] == main:
        return Q, psi, D, home_pose
    centre = 0.5 * (setup.chain.lower_rad + setup.chain.upper_rad)
    group = nodes[comp[nodes] == main]
    pick = int(group[np.argmin(np.abs(Q[group] - centre).max(axis=1))])
    Q, psi, D = with_node_moved(arm, Q, psi, D, 0, Q[pick], float(psi[pick]))
    return Q, psi, D, pick - 1


def _give_up_early(setup: Setup, D: np.ndarray, graph: TransitionCheck, first: int) -> None:
    """A SessionError saying why and what to do when repairs cannot help: moves fail almost everywhere
    (fewer than one in ten feasible) and fewer than a quarter of the design's poses link to home."""
    comp = components(np.isfinite(D))
    linked = int(np.sum(comp[first:] == comp[0]))
    k = D.shape[0] - first
    if k < 8 or linked >= k / 4 or graph.ok.mean() >= 0.1:
        return
    counts = Counter(str(r) for r in graph.reason if r != "ok").most_common(3)
    why = ", ".join(f"{n} {TRANSITION_REASONS.get(r, r)}" for r, n in counts)
    raise SessionError(
        f"no runnable session of these poses: only {int(graph.ok.sum())} of {graph.ok.size} moves between them "
        f"are feasible on the measurer's branch ({why}); {linked} of the {k} poses link to home; the limb's "
        "straight joint-space moves between poses near its limits leave the measurer's workspace; nearest fix: "
        "plan fewer poses, narrower [joints] limits_deg (shorter moves), the limb's base nearer the measurer "
        f"([base] xyz_m), {widen_hint(setup)}, or the poses alone ({option('session', False)})"
    )


def _repair_gap(state: ChainState, a: int, b: int, end: int | None) -> None:
    """One repair of the tour's unreachable move a -> b (see :mod:`.session_repair`)."""
    comp = components(np.isfinite(state.D))
    A, B = np.flatnonzero(comp == comp[a]), np.flatnonzero(comp == comp[b])
    if 0 in A:
        small, main = b, A
    elif 0 in B:
        small, main = a, B
    else:
        small, main = (a, B) if np.sum(A < state.n_required) <= np.sum(B < state.n_required) else (b, A)
    main = main[main < state.n_required]
    # a via-pose, else another elbow angle at the pose left out (both tried at once on two cores)
    if state.via_or_elbow(A, B, len(state.vias) < _MAX_VIAS, int(small) if small >= state.first else None, main):
        return
    if small < state.first:  # the end pose links nothing: nothing to swap or drop
        raise SessionError(
            f"the session's end pose cannot be reached from its start on the measurer's branch "
            f"(no chain of feasible moves); nearest fix: {widen_hint(state.arm.setup)}"
        )
    reason = f"no feasible chain of moves reaches it from {_node_words(b if small == a else a, end)}"
    i = int(small) - state.first
    if not state.swap(i, reason, reach=main):
        if 2 * (len(state.dropped) + 1) > len(state.dropped) + len(state.design):
            raise SessionError(
                f"no runnable session: more than half of the design's poses cannot be chained (the last: "
                f"{reason}); nearest fix: plan fewer poses, {widen_hint(state.arm.setup)}, or the poses alone "
                f"({option('session', False)})"
            )
        state.drop(i, reason)


def _first_node(state: ChainState, home_row: int | None) -> int | None:
    """The node of the design pose the session is bolted at (measured first), if it is still in the design."""
    if home_row is None or home_row not in state.design:
        return None
    return state.first + state.design.index(home_row)


def _tour(
    state: ChainState, checkers: list[SessionArm], end: int | None, home_row: int | None = None
) -> SessionOrder:
    """The order of least time over the move graph whose moves also hold on every other model of
    ``checkers`` (:class:`SessionArm`, the nominal of a resumed session), repairing the graph as needed."""
    for _ in range(6 * len(state.design) + 10):
        if len(state.design) == 0:
            break
        tour = session_order(state.D, state.n_required, end=end, first=_first_node(state, home_row))
        if not tour.feasible:
            _repair_gap(state, *tour.infeasible[0], end)
            continue
        bad = None
        for arm in checkers:
            v, pa, pb = check_tour(arm, state.Q, state.P, tour.paths)
            state.checked += pa.size
            if not v.ok.all():
                bad = (pa[~v.ok], pb[~v.ok])
                break
        if bad is None:
            return tour
        state.D[bad[0], bad[1]] = state.D[bad[1], bad[0]] = np.inf  # not on the other model
    raise SessionError(
        f"no pose of the design chains into a session from the start pose on the measurer's branch; "
        f"nearest fix: {widen_hint(state.arm.setup)}, or set [plan] home_deg nearer the poses"
    )


def chain_design(
    setup: Setup,
    q_pool_rad: npt.ArrayLike,
    blocks: np.ndarray,
    F0: np.ndarray,
    picked: npt.ArrayLike,
    bound: Bound | None,
    n_params: int,
    settings: SessionSettings | None = None,
    start_rad: npt.ArrayLike | None = None,
    *,
    end_rad: npt.ArrayLike | None = None,
    branch: int | None = None,
    start_psi: float | None = None,
    offset_rad: npt.ArrayLike | None = None,
    min_separation_rad: float = 0.0,
    labels: Sequence[str] | None = None,
    also_at: Setup | None = None,
) -> tuple[RunnableSession, np.ndarray]:
    """Chain the design ``picked`` (k,) (rows of the feasible pool ``q_pool_rad`` (N, n) with
    information blocks (N, r, m) and prior information F0 (m, m)) into a session.

    ``start_rad`` (n,): where the session starts (and ends) instead of ``[plan] home_deg`` (the
    last pose measured); ``end_rad``: where it ends instead, when not there (where it began);
    ``branch``/``start_psi``: the measurer's branch and elbow angle at the start (a resumed
    session keeps them); ``offset_rad`` (n,): the limb's joint offsets of the model the foot
    pose is computed on; ``min_separation_rad``: swapped-in poses keep this far from the others;
    ``labels`` (k,): the design poses' labels (default: ``1..k`` in measuring order); ``also_at``:
    a second model (the nominal setup, when ``setup`` is at an estimate) every pose and move must
    hold on too.

    Returns ``(session, rows)``: the :class:`RunnableSession` and the pool rows of its poses in
    measuring order (some may be swaps; fewer than k when poses had to be dropped, which
    ``session.warnings`` states). Raises :class:`SessionError` when no pose chains at all.
    """
    settings = session_settings_of(setup) if settings is None else settings
    t0 = time.perf_counter()
    q_pool = np.asarray(q_pool_rad, dtype=float)
    design = [int(p) for p in np.asarray(picked).reshape(-1)]
    home = check_home(setup, plan_settings(setup).home_rad if start_rad is None else start_rad)
    end = None if end_rad is None else np.asarray(end_rad, dtype=float)
    arm, Q, psi, why, first, home_pose = _start(setup, settings, q_pool, design, home, end, branch, start_psi, offset_rad)
    # the graph on the model; the tour's moves on the prior corners too (_tour): checked where they matter
    bolted = ChainState(arm, q_pool, blocks, F0, design, Q, psi.copy(), np.full((Q.shape[0],) * 2, np.nan),
                        first=first, min_separation_rad=min_separation_rad, labels=list(labels or []))
    swaps = _swaps_ahead(bolted, why[first:], settings, also_at)  # on another core, beside the graph's checks
    (D, (pi, _, graph)), found = move_times_beside(dataclasses.replace(arm, corners=()), Q, psi, swaps)
    if home_pose is not None and first == 1:
        Q, psi, D, home_pose = _home_in_main_group(setup, arm, Q, psi, D, home_pose)
    _give_up_early(setup, D, graph, first)
    state = dataclasses.replace(bolted, Q=Q, P=psi.copy(), D=D, checked=pi.size)

    def eff(rows: Sequence[int]) -> float | None:
        return None if bound is None else float(d_efficiency(state.log_det(rows), bound, n_params))

    eff_selected = eff(design)
    home_row = None if home_pose is None else design[home_pose]
    swapped = found is not None and Q is bolted.Q and _take_swaps(state, found)  # home moved: swapped again
    checkers = ([arm] if arm.corners else []) + ([] if swapped else _feasible_poses(state, why[first:], settings, also_at))
    tour = _tour(state, checkers, 1 if first == 2 else None, home_row)
    order = np.asarray(tour.order, int)  # node - 1
    if first == 2:
        order = order[:-1]  # the end node is the last stop, not a pose
    rows = np.array(state.design, int)[order + 1 - first]
    pose_labels = [state.labels[i] for i in order + 1 - first] if state.labels else None
    warnings = _dropped_warning(state, int(np.size(picked)), len(rows), eff_selected, eff(list(rows)))
    session = assemble_session(
        arm, settings, state.Q, state.P, order, tour.paths,
        labels=pose_labels or [str(i + 1) for i in range(len(rows))],
        end=1 if first == 2 else None,
        d_efficiency_selected=eff_selected,
        d_efficiency_session=eff(list(rows)),
        swaps=tuple(state.swaps),
        dropped=tuple(state.dropped),
        warnings=tuple(warnings),
        transitions_checked=state.checked,
        check_seconds=time.perf_counter() - t0,
    )
    return session, rows


def _dropped_warning(
    state: ChainState, k: int, kept: int, eff_selected: float | None, eff_session: float | None
) -> list[str]:
    """The warning of a shorter session: how many poses it measures, why one was left out, what it costs."""
    if not state.dropped:
        return []
    cost = "" if eff_selected is None or eff_session is None else f"; D-efficiency {100 * eff_selected:.2f} % -> {100 * eff_session:.2f} %"
    return [
        f"the session measures {kept} of the {k} planned poses: {len(state.dropped)} left out "
        f"({state.dropped[0][1]}){cost}"
    ]


def _start(
    setup: Setup,
    settings: SessionSettings,
    q_pool: np.ndarray,
    design: list[int],
    home: np.ndarray | None,
    end: np.ndarray | None,
    branch: int | None,
    start_psi: float | None,
    offset_rad: npt.ArrayLike | None,
) -> tuple[SessionArm, np.ndarray, np.ndarray, np.ndarray, int, int | None]:
    """``(arm, Q, psi, why, first, home_pose)``: the branch, the nodes (home, the end, the design), their
    elbow angles and states; ``home_pose`` the design pose bolted at (None: a given home)."""
    fixed = [home[None]] if home is not None else []
    fixed += [end[None]] if end is not None else []
    nodes = np.vstack([*fixed, q_pool[design]])
    branches = range(8) if branch is None else [int(branch)]
    offset = None if offset_rad is None else np.asarray(offset_rad, dtype=float)
    arm, psi, _, why = choose_branch(setup, settings, nodes, np.arange(len(fixed)), branches=branches, offset_rad=offset)
    home_pose = None
    if home is None:  # bolt at the feasible design pose nearest the joint box's centre, measured first
        centre = 0.5 * (setup.chain.lower_rad + setup.chain.upper_rad)
        ok = np.flatnonzero(why == "ok")
        if ok.size:
            home_pose = int(ok[np.argmin(np.abs(nodes[ok] - centre).max(axis=1))])
            home, h_psi = nodes[home_pose], float(psi[home_pose])
        else:
            home, h_psi = _home_node(setup, arm, q_pool, None)
        psi, why = np.concatenate([[h_psi], psi]), np.concatenate([["ok"], why])
    elif why[0] != "ok":
        _home_node(setup, arm, q_pool, home)  # raises, naming why
    if start_psi is not None and np.isfinite(start_psi):
        psi[0] = start_psi  # the robots stand there already, elbow as measured
    first = 2 if end is not None else 1
    if end is not None and why[1] != "ok":
        first = 1  # it cannot end there: it returns to its start
        psi, why, nodes = np.delete(psi, 1), np.delete(why, 1), np.delete(nodes, 1, axis=0)
    Q = np.vstack([home[None], nodes[1:first], q_pool[design]])
    return arm, Q, psi, why, first, home_pose


def _feasible_poses(
    state: ChainState, why: np.ndarray, settings: SessionSettings, also_at: Setup | None
) -> list[SessionArm]:
    """Swap (or drop) the design poses infeasible on the branch (and on ``also_at``'s model, the nominal
    of a resumed session); returns the other models every move must hold on."""
    for i in reversed(np.flatnonzero(why != "ok")):
        reason = f"not feasible on the session's measurer branch ({TRANSITION_REASONS[why[i]]})"
        if not state.swap(int(i), reason):
            state.drop(int(i), reason)
    if also_at is None:
        return []
    other = session_arm(also_at, settings, state.arm.branch)
    _, _, nominal_why = pose_states(other, state.Q[state.first :])
    for i in reversed(np.flatnonzero(nominal_why != "ok")):
        reason = f"not feasible on the nominal model ({TRANSITION_REASONS[nominal_why[i]]})"
        if not state.swap(int(i), reason):
            state.drop(int(i), reason)
    return [other]


Swapped = tuple[list[int], np.ndarray, np.ndarray, np.ndarray, set[int], list[tuple[int, str]], int, int]
"""The swaps of :func:`_feasible_poses` found ahead: the design, the nodes, their elbow angles, the rows of
the move graph they wrote (NaN elsewhere), the pool rows tried, the swaps, the poses dropped, the moves checked."""


def _swaps_ahead(
    bolted: ChainState, why: np.ndarray, settings: SessionSettings, also_at: Setup | None
) -> Callable[[], Swapped | None] | None:
    """A call swapping the design's poses infeasible on the branch (:func:`_feasible_poses`) on a copy of
    ``bolted``, the chain whose move graph is not known yet (NaN: a swap writes its pose's row of the graph,
    and reads nothing else of it), to run beside the graph's checks on another core; None where none
    is needed, on one core, or with a second model. The call gives None where the swaps fail (they are then
    done again after the graph, so that its errors come first, as on one core)."""
    if also_at is not None or (why == "ok").all() or not forked_calls.will_fork():
        return None
    ahead = dataclasses.replace(bolted, design=list(bolted.design), labels=list(bolted.labels), vias=[], removed=set(),
                                swaps=[], dropped=[])  # its own lists: it may run in this process

    def swapped() -> Swapped | None:
        try:
            _feasible_poses(ahead, why, settings, None)
        except Exception:  # raised again where it is raised on one core
            return None
        return (ahead.design, ahead.Q, ahead.P, ahead.D, ahead.removed, ahead.swaps, len(ahead.dropped),
                ahead.checked)

    return swapped


def _take_swaps(state: ChainState, ahead: Swapped) -> bool:
    """The swaps found ahead put in ``state`` (the graph's rows they wrote over the graph): what
    :func:`_feasible_poses` does on it, number for number; False (nothing changed) where a pose was dropped."""
    design, Q, P, D, removed, swaps, dropped, checked = ahead
    if dropped:
        return False
    state.design[:] = design
    state.Q, state.P, state.D = Q, P, np.where(np.isnan(D), state.D, D)
    state.removed, state.swaps, state.checked = removed, swaps, state.checked + checked
    return True
