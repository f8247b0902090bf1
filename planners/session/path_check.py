"""One elbow-angle path per move checked: the coarse pass, the refined grid, the elbow band.

:func:`check_paths` checks T moves of the limb, each with one elbow-angle path of the
measurer (:func:`~optcal.planners.session.bend_paths.elbow_path`, one bend each), as
:mod:`.transition_check` describes: a coarse pass (a failing waypoint fails the move
whatever the resolution), then the survivors' grids refined until no joint of either
arm steps more than the resolution, checked (over the elbow band when one is set). A
feasibility-only check (``only_ok``) stops refining a move once a waypoint of its grid fails
a clearance-free reason: that waypoint lies on the path, so the move fails at any resolution
(on the examples' 123 000 moves, every branch, bend and resolution: the same verdicts for
6-45 % fewer waypoints).
Every waypoint of every move is one row of a single batch, and a row's numbers do not
depend on the others (so a move's verdict does not depend on which moves are checked
with it). :mod:`.transition_check` tries the bends and groups the moves.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from optcal.planners.pool.shared_workspace import REASON_WORDS
from optcal.planners.reachability.spherical_arm_ik import PreparedPoses
from optcal.planners.session.bend_paths import coarse_counts, elbow_path
from optcal.planners.session.leg_grids import LegCapsules, LegGrids
from optcal.planners.session.session_arm import CORNER, SessionArm, branch_solution

__all__ = ["TRANSITION_REASONS", "VERDICT_FIELDS", "Paths", "TransitionCheck", "check_paths", "path_points"]

TRANSITION_REASONS = {
    **{k: v for k, v in REASON_WORDS.items() if k != "singularity"},
    "out of reach": "the measurer cannot follow the foot on its branch (out of reach)",
    "leg joint limits": "the leg would pass its joint limits",
    "branch change": ("the measurer would have to jump between IK branches (the path crosses a singularity)"),
    "elbow band": "the measurer's elbow has no room to stray from the planned angle here",
    "branch margin": "the measurer would come within [plan] branch_margin_deg of a branch change (a2, a4 or a6 near 0)",
}
TRANSITION_REASONS.update(
    {f"{k}{CORNER}": f"{v} on a robot the setup's prior allows (a prior corner, [plan] robust_k)"
     for k, v in list(TRANSITION_REASONS.items()) if k != "ok"}
)
"""Words of :attr:`TransitionCheck.reason`."""

_MAX_REFINE = 4  # grid refinements before a jump is called a branch change
_MAX_WAYPOINTS = 5000  # per transition: beyond, the measurer's joints race near a singularity
_MAX_GROWTH = 8  # a grid refined past this many times its first estimate is a jump
_BAND_JUMP = 3.0  # a band path stepping more than this many resolutions jumps branch

@dataclass(frozen=True)
class TransitionCheck:
    """Verdicts of T transitions.

    Attributes:
        ok: (T,) every waypoint feasible (over the elbow band when one is checked).
        reason: (T,) keys of :data:`TRANSITION_REASONS` ("ok", or why the first bad waypoint fails).
        fail_fraction: (T,) path parameter s in [0, 1] of the first bad waypoint (NaN if ok).
        min_margin_rad: (T,) least distance of the measurer's joints to its hard limits [rad].
        min_clearance_m: (T,) least body clearance along the path [m] (inf if unchecked).
        duration_s: (T,) the estimated time of the move [s] (inf if not ok): the speed-only time,
            what the order is searched on (the session's moves then get their time laws).
        n_waypoints: (T,) waypoints (both ends included).
        n_points_checked: total waypoints evaluated, refinements included.
        bend_rad: (T,) the bend of the elbow-angle path kept (see :func:`check_transitions`).
        speed_only_s: (T,) the least time under the speed limits alone [s] (inf if not ok).
        in_band: (T,) where a transition fails, whether it fails only with the elbow off the plan.
    """

    ok: np.ndarray
    reason: np.ndarray
    fail_fraction: np.ndarray
    min_margin_rad: np.ndarray
    min_clearance_m: np.ndarray
    duration_s: np.ndarray
    n_waypoints: np.ndarray
    n_points_checked: int
    bend_rad: np.ndarray | None = None
    speed_only_s: np.ndarray | None = None
    in_band: np.ndarray | None = None

    def words(self, t: int) -> str:
        """Why transition ``t`` fails, in words."""
        text = TRANSITION_REASONS.get(str(self.reason[t]), str(self.reason[t]))
        if self.in_band is not None and self.in_band[t]:
            text += " with the elbow at the edge of its band"
        return text


VERDICT_FIELDS = ("ok", "reason", "fail_fraction", "min_margin_rad", "min_clearance_m", "duration_s", "n_waypoints",
           "speed_only_s", "in_band")


Paths = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""``(qa (T, n), qb (T, n), psi_a (T,), dpsi (T,), bend (T,))``: T moves' ends, elbow angles and bends."""


def path_points(
    session: SessionArm,
    qa: np.ndarray,
    qb: np.ndarray,
    psi_a: np.ndarray,
    dpsi: np.ndarray,
    bend: np.ndarray,
    m: np.ndarray,
    grids: LegGrids | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """T paths on uniform grids of m (T,) points: ``(transition index, s, q_leg, q_arm)``, flattened;
    the elbow at :func:`elbow_path`. ``grids``: the limb's side of these T
    moves' grids where kept (:class:`~optcal.planners.session.leg_grids.LegGrids`; the same numbers)."""
    return _solved_grid(session, (qa, qb, psi_a, dpsi, bend), m, grids)[:4]


def _solved_grid(
    session: SessionArm, sub: Paths, m: np.ndarray, grids: LegGrids | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, PreparedPoses]:
    """:func:`path_points` and the flange targets' psi-independent IK data (the grid solved again at
    other elbow angles by :func:`_at_elbow`)."""
    grids = LegGrids(session, sub[0], sub[1]) if grids is None else grids
    idx, s, q_leg, prep = grids.grid(m)
    return idx, s, q_leg, _at_elbow(session, sub, idx, s, prep, 0.0), prep


Grid = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""``(m, idx, s, q_leg, q_arm)``: T paths solved on uniform grids of m (T,) points (:func:`_solved_grid`;
the prepared targets stay in the :class:`~optcal.planners.session.leg_grids.LegGrids`)."""


def _regrid(session: SessionArm, sub: Paths, m: np.ndarray, grid: Grid | None, grids: LegGrids) -> tuple[Grid, int]:
    """``(grid, rows solved)``: the paths on grids of m points, solving only the paths whose count
    changed since ``grid`` (the others' rows kept: a row's numbers do not depend on the others)."""
    if grid is None:
        idx, s, q_leg, q_arm, _ = _solved_grid(session, sub, m, grids=grids)
        return (m, idx, s, q_leg, q_arm), idx.size
    changed = np.flatnonzero(m != grid[0])
    if changed.size == 0:
        return (m, *grid[1:]), 0
    part: Paths = (sub[0][changed], sub[1][changed], sub[2][changed], sub[3][changed], sub[4][changed])
    new = _solved_grid(session, part, m[changed], grids=grids.of(changed))
    old_idx = grid[1]
    keep = ~np.isin(old_idx, changed)
    order = np.argsort(np.concatenate([old_idx[keep], changed[new[0]]]), kind="stable")  # by path, then s

    def joined(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.concatenate([a[keep], b])[order]

    idx = joined(old_idx, changed[new[0]])
    s, q_leg, q_arm = (joined(a, b) for a, b in zip(grid[2:5], new[1:4], strict=True))
    return (m, idx, s, q_leg, q_arm), new[0].size


def _at_elbow(
    session: SessionArm, sub: Paths, idx: np.ndarray, s: np.ndarray, prep: PreparedPoses, shift: float
) -> np.ndarray:
    """The measurer (K, 7) [rad] on the prepared grid ``(idx, s)`` with the elbow at :func:`elbow_path` + shift
    (what :meth:`SessionArm.solve` gives there)."""
    _, _, psi_a, dpsi, bend = sub
    psi = elbow_path(psi_a[idx], dpsi[idx], bend[idx], s) + shift
    return branch_solution(session.arm, None, session.branch, psi, prep)


def _steps(
    idx: np.ndarray, q_leg: np.ndarray, q_arm: np.ndarray, T: int, session: SessionArm
) -> tuple[np.ndarray, np.ndarray]:
    """Per transition: the largest joint step [rad] (inf where a waypoint has no solution) and the
    speed-only time [s] along its grid (the order's estimate)."""
    d = np.abs(np.diff(np.concatenate([q_leg, q_arm], axis=1), axis=0))
    same = idx[1:] == idx[:-1]
    d, at = np.where(np.isnan(d[same]), np.inf, d[same]), idx[1:][same]
    big = np.zeros(T)
    np.maximum.at(big, at, d.max(axis=1))
    dt = np.zeros(T)
    np.add.at(dt, at, (d / session.speed_rad_s).max(axis=1))
    return big, dt


def _first_failure(idx: np.ndarray, reason: np.ndarray, T: int) -> np.ndarray:
    """Row (T,) of each transition's first failing waypoint, -1 where none fails."""
    first = np.full(T, -1)
    rows = np.flatnonzero(reason != "ok")
    if rows.size:
        t_bad, pos = np.unique(idx[rows], return_index=True)
        first[t_bad] = rows[pos]
    return first


def _jumps(idx: np.ndarray, q_leg: np.ndarray, q_arm: np.ndarray, limit: float) -> np.ndarray:
    """(N,) waypoints whose largest joint step from the previous one (same transition) exceeds ``limit``."""
    step = np.zeros(idx.size)
    same = idx[1:] == idx[:-1]
    with np.errstate(invalid="ignore"):
        step[1:] = np.where(same, np.abs(np.diff(np.concatenate([q_leg, q_arm], 1), axis=0)).max(1), 0)
    return step > limit


def _failing(
    session: SessionArm, idx: np.ndarray, q_leg: np.ndarray, q_arm: np.ndarray, among: np.ndarray
) -> np.ndarray:
    """(T,) the moves of ``among`` (T,) with a waypoint failing a clearance-free reason
    (:meth:`SessionArm.limit_reasons`, evaluated on those moves' waypoints only)."""
    rows = np.flatnonzero(among[idx])
    _, reason = session.limit_reasons(q_leg[rows], q_arm[rows])
    bad = np.zeros(among.size, bool)
    bad[idx[rows[reason != "ok"]]] = True
    return bad


def _band_verdict(
    session: SessionArm, sub: Paths, grid: tuple[np.ndarray, np.ndarray, np.ndarray, PreparedPoses], why: np.ndarray,
    legs: LegCapsules, only_ok: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """The refined grid ``(idx, s, q_leg, prepared targets)`` re-checked with the elbow at both ends of the
    band: ``(why, in_band, margin, clearance)`` per waypoint (the band's failures where the plan's own angle
    passes) and the number of waypoints evaluated; ``legs``: the limb's capsules on the grid (placed once for
    the three elbow paths). ``only_ok``: each end of the band only on the moves no waypoint fails yet (a
    failing move fails whatever the band adds; its waypoints get ``inf`` margin and clearance from the band)."""
    idx, s, q_leg, prep = grid
    why, in_band = why.copy(), np.zeros(idx.size, bool)  # filled in place (the caller's array left as it is)
    margin_b, clear_b = np.full(idx.size, np.inf), np.full(idx.size, np.inf)
    evaluated = 0
    session = dataclasses.replace(session, corners=())  # the prior corners hold at the planned elbow angle
    for shift in (-session.band_rad, session.band_rad):
        rows = np.flatnonzero(~_failed_moves(idx, why)[idx]) if only_ok else np.arange(idx.size)
        if rows.size == 0:
            break
        i_r, evaluated = idx[rows], evaluated + rows.size
        whole = rows.size == idx.size
        q_arm = _at_elbow(session, sub, i_r, s[rows], prep if whole else prep.rows(rows), shift)
        at = legs.at if whole else (lambda r, rows=rows: legs.at(rows[r]))
        margin, clearance, why_b = session.evaluate(q_leg[rows], q_arm, at)
        jump = _jumps(i_r, q_leg[rows], q_arm, _BAND_JUMP * session.resolution_rad)
        why_b = np.where((why_b == "ok") & jump, "branch change", why_b)
        new = (why[rows] == "ok") & (why_b != "ok")
        why[rows], in_band[rows] = np.where(new, why_b, why[rows]), in_band[rows] | new
        margin_b[rows], clear_b[rows] = np.minimum(margin_b[rows], margin), np.minimum(clear_b[rows], clearance)
    return why, in_band, margin_b, clear_b, evaluated


def _failed_moves(idx: np.ndarray, why: np.ndarray) -> np.ndarray:
    """(T,) the moves with a failing waypoint, of waypoints ``idx`` (ascending) and their reasons ``why``."""
    failed = np.zeros(idx[-1] + 1 if idx.size else 0, bool)
    failed[idx[why != "ok"]] = True
    return failed


def _evaluate(
    session: SessionArm, idx: np.ndarray, q_leg: np.ndarray, q_arm: np.ndarray, only: str = "all",
    legs: LegCapsules | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`SessionArm.evaluate` of waypoints of moves ``idx`` (ascending); the clearance (and the prior
    corners) left out where a clearance-free reason has decided: ``only="first"`` on the waypoints after
    each move's first such failure (each move's first failure is the same), ``only="ok"`` on every
    waypoint of a move such a reason fails (its verdict then names one of its failures, not the first);
    "all": everywhere. The waypoints evaluated are the same, row by row. ``legs``: the limb's capsules
    at the waypoints where kept."""
    if only == "all":
        return session.evaluate(q_leg, q_arm, None if legs is None else legs.at)
    margin, reason = session.limit_reasons(q_leg, q_arm)
    T = idx[-1] + 1 if idx.size else 0
    bad = np.flatnonzero(reason != "ok")
    if only == "ok":
        rows = np.flatnonzero(~_failed_moves(idx, reason)[idx])
    else:
        stop = np.full(T, idx.size)  # each move's first failing row (its rows are consecutive)
        np.minimum.at(stop, idx[bad], bad)
        rows = np.flatnonzero((np.arange(idx.size) < stop[idx]) & (reason == "ok"))
    clearance = np.full(idx.size, np.inf)
    if rows.size:
        at = None if legs is None else (lambda r: legs.at(rows[r]))
        margin[rows], clearance[rows], reason[rows] = session.evaluate(q_leg[rows], q_arm[rows], at)
    return margin, clearance, reason


def _all_ok(T: int) -> dict[str, np.ndarray]:
    """The fields of a verdict of T moves before any check: every move ok, nothing measured yet."""
    return {
        "ok": np.ones(T, bool),
        "reason": np.full(T, "ok", dtype=object),
        "fail_fraction": np.full(T, np.nan),
        "min_margin_rad": np.full(T, np.inf),
        "min_clearance_m": np.full(T, np.inf),
        "duration_s": np.full(T, np.inf),
        "n_waypoints": np.zeros(T, int),
        "speed_only_s": np.full(T, np.inf),
        "in_band": np.zeros(T, bool),
    }


def check_paths(
    session: SessionArm, qa: np.ndarray, qb: np.ndarray, psi_a: np.ndarray, dpsi: np.ndarray, bend: np.ndarray,
    only_ok: bool = False, grids: LegGrids | None = None,
) -> TransitionCheck:
    """Check T paths (one elbow-angle bend each): coarse pass, then the refined grid of the survivors.

    ``only_ok``: only :attr:`TransitionCheck.ok` and the feasible moves' fields are asked for (:func:`_evaluate`,
    :func:`_failing`): a failing move's reason, fraction, margin and clearance may then differ.
    ``grids``: the limb's side of these T moves' grids, kept for other checks of the same moves
    (:class:`~optcal.planners.session.leg_grids.LegGrids`; the same verdicts)."""
    T = qa.shape[0]
    res = session.resolution_rad
    span = np.abs(qb - qa).max(axis=1)
    out = _all_ok(T)
    checked = 0
    if T == 0:  # no moves: an empty verdict (the grids below need a first waypoint)
        out["reason"] = out["reason"].astype(str)
        return TransitionCheck(n_points_checked=0, **out)
    # coarse pass: a failing waypoint fails the path, whatever the resolution
    m = coarse_counts(span, res)
    grids = LegGrids(session, qa, qb) if grids is None else grids
    idx, s, q_leg, q_arm = path_points(session, qa, qb, psi_a, dpsi, bend, m, grids=grids)
    checked += idx.size
    _, _, why = _evaluate(session, idx, q_leg, q_arm, "ok" if only_ok else "first")
    first = _first_failure(idx, why, T)
    fail = first >= 0
    out["ok"][fail], out["reason"][fail], out["fail_fraction"][fail] = False, why[first[fail]], s[first[fail]]
    live = np.flatnonzero(~fail)
    # refine the survivors until no joint of either arm steps more than the resolution
    ends = q_arm[np.concatenate([[0], np.cumsum(m)[:-1]])], q_arm[np.cumsum(m) - 1]
    with np.errstate(invalid="ignore"):
        arm_span = np.nan_to_num(np.abs(ends[1] - ends[0]).max(axis=1))
    m = np.maximum(np.ceil(np.maximum(span, arm_span)[live] / res).astype(int) + 1, 2)
    cap = np.minimum(_MAX_GROWTH * m, _MAX_WAYPOINTS)  # beyond: a jump, not a fast continuous motion
    sub: Paths = (qa[live], qb[live], psi_a[live], dpsi[live], bend[live])
    grid: Grid | None = None
    live_grids, gridded = grids.of(live), m
    for _ in range(_MAX_REFINE + 1):
        if live.size == 0:
            break
        grid, new_rows = _regrid(session, sub, m, grid, live_grids)
        gridded, idx, s, q_leg, q_arm = grid
        checked += new_rows
        big, dt = _steps(idx, q_leg, q_arm, live.size, session)
        coarse = big > res * (1 + 1e-9)
        if only_ok:  # a waypoint failing a clearance-free reason fails its move at any resolution: not refined
            coarse &= ~_failing(session, idx, q_leg, q_arm, coarse)
        if not coarse.any():
            break
        with np.errstate(invalid="ignore", over="ignore"):
            grow = np.where(np.isfinite(big), np.ceil((m - 1) * big / res * 1.05), np.inf)
        stuck = coarse & (m >= cap)
        m = np.where(coarse, np.minimum(np.maximum(grow, m + 1), cap), m).astype(int)
        if not (coarse & ~stuck).any():
            break
    if live.size:
        legs = LegCapsules(session, q_leg)
        margin, clearance, why = _evaluate(session, idx, q_leg, q_arm, "ok" if only_ok else "all", legs)
        # still too coarse: the solution jumps (it crosses a singularity where the branch changes)
        why = np.where((why == "ok") & _jumps(idx, q_leg, q_arm, res * (1 + 1e-9)), "branch change", why)
        in_band = np.zeros(idx.size, bool)
        if session.band_rad > 0:
            prep = live_grids.grid(gridded)[3]  # the grid's prepared targets: from the store (solved again where it is full)
            why, in_band, m_b, c_b, evaluated = _band_verdict(session, sub, (idx, s, q_leg, prep), why, legs, only_ok)
            margin, clearance = np.minimum(margin, m_b), np.minimum(clearance, c_b)
            checked += evaluated
        first = _first_failure(idx, why, live.size)
        bad = first >= 0
        out["ok"][live[bad]] = False
        out["reason"][live[bad]] = why[first[bad]]
        out["fail_fraction"][live[bad]] = s[first[bad]]
        out["in_band"][live[bad]] = in_band[first[bad]]
        mm, cc = np.full(live.size, np.inf), np.full(live.size, np.inf)
        np.minimum.at(mm, idx, margin)
        np.minimum.at(cc, idx, clearance)
        out["min_margin_rad"][live], out["min_clearance_m"][live] = mm, cc
        out["duration_s"][live] = out["speed_only_s"][live] = np.where(bad, np.inf, dt)
        out["n_waypoints"][live] = m
    out["reason"] = out["reason"].astype(str)
    return TransitionCheck(n_points_checked=checked, **out)
