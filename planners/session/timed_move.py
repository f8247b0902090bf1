"""A checked move as the robots run it: both robots' path, its time law, its waypoints; the session's motion.

A move from limb pose ``q_a`` to ``q_b``: the limb along ``q(s) = q_a + s (q_b -
q_a)``, the measurer's elbow along :func:`~optcal.planners.session.transition_check.elbow_path`,
the measurer's joints its closed-form IK on the session's branch.

**Pace.** Where the measurer's joints race (near a singularity) the move must
go slowly, elsewhere it need not: the path is re-parametrised by ``u(s)``, its
speed-only time normalised to [0, 1] (``du/ds = rho(s)``, the largest
``|dq_j/ds| / v_j`` over the joints, enveloped so that ``|d ln rho / ds| <=``
:data:`PACE_SLOPE`: the pace changes smoothly, within the accelerations). The
time law (:mod:`optcal.planners.session.time_law`: all joints synchronised, at
rest at both ends) times ``u``, from the path's derivative bounds in ``u`` on a
grid four times finer than the check's, with a 5 % margin.

Its waypoints are the check's grid (every joint step within the resolution)
plus the law's phase ends, each with its time, the limb's positions,
velocities and accelerations, and the measurer's positions. Every joint of
the limb moves as ``q_a + (q_b - q_a) s(t)``, so a controller's quintic
through these points (``leg_trajectory.yaml``) stays on the checked line; only
its timing between the points is the spline's.

:class:`SessionMotion` is the whole session at any instant (what a simulated
recording or a rehearsal samples): the moves one after the other, the robots
at rest during every measurement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.planners.session.session_arm import SessionArm
from optcal.planners.session.time_law import TimeLaw, time_law
from optcal.planners.session.transition_check import (
    Paths,
    TransitionCheck,
    elbow_change_rad,
    elbow_path,
    path_points,
)

__all__ = ["PACE_SLOPE", "Pace", "SessionMotion", "TimedMove", "Waypoints", "timed_moves"]

_FINE = 4  # the time law's derivative bounds come from a grid this many times finer than the check's
_MARGIN = 1.05  # on the derivative bounds: sampled on a grid, curved between its points
_MIN_DT_S = 1e-6  # waypoints closer in time than this merge (a trajectory's times must increase)
PACE_SLOPE = 4.0
"""Largest ``|d ln rho / ds|`` of a move's pace (rho may change by e^4 over a whole move)."""


@dataclass(frozen=True)
class Pace:
    """A move's re-parametrisation ``u(s)`` (see the module docstring), piecewise quadratic.

    Attributes:
        s_grid: (G,) uniform grid of the path parameter s in [0, 1].
        rho: (G,) ``du/ds`` at the grid points (linear between them), > 0.
        u_grid: (G,) u at the grid points, 0 to 1.
    """

    s_grid: np.ndarray
    rho: np.ndarray
    u_grid: np.ndarray

    @classmethod
    def of(cls, q_grid: np.ndarray, speed_rad_s: np.ndarray) -> Pace:
        """The pace of a path sampled on a uniform grid (G, J) of s, for usable joint speeds (J,)."""
        G = q_grid.shape[0]
        s = np.linspace(0.0, 1.0, G)
        h = 1.0 / (G - 1)
        need = (np.abs(np.diff(q_grid, axis=0)) / speed_rad_s).max(axis=1) / h  # (G - 1,) s per unit s
        r = np.maximum(np.concatenate([need[:1], need]), np.concatenate([need, need[-1:]]))
        decay = np.exp(-PACE_SLOPE * h)
        for i in range(1, G):  # the envelope: never faster than the speeds allow, smooth in log
            r[i] = max(r[i], r[i - 1] * decay)
        for i in range(G - 2, -1, -1):
            r[i] = max(r[i], r[i + 1] * decay)
        r = np.maximum(r, 1e-12 * max(float(r.max()), 1e-300))
        u = np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * h)])
        return cls(s, r / u[-1], u / u[-1])

    def u_of_s(self, s: npt.ArrayLike) -> np.ndarray:
        """u (M,) at path parameters s (M,)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        h = self.s_grid[1] - self.s_grid[0]
        k = np.clip((s / h).astype(int), 0, self.s_grid.size - 2)
        x = s - self.s_grid[k]
        c = (self.rho[k + 1] - self.rho[k]) / h
        return self.u_grid[k] + self.rho[k] * x + 0.5 * c * x**2

    def s_of_u(self, u: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, ds/du, d²s/du²)`` (M,) at u (M,) in [0, 1]."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        h = self.s_grid[1] - self.s_grid[0]
        k = np.clip(np.searchsorted(self.u_grid, u, side="right") - 1, 0, self.s_grid.size - 2)
        du = u - self.u_grid[k]
        c = (self.rho[k + 1] - self.rho[k]) / h
        x = 2.0 * du / (self.rho[k] + np.sqrt(np.maximum(self.rho[k] ** 2 + 2.0 * c * du, 0.0)))
        rho = self.rho[k] + c * x
        return self.s_grid[k] + x, 1.0 / rho, -c / rho**3


@dataclass(frozen=True)
class Waypoints:
    """One move's waypoints (M of them), both ends included; times from the move's start.

    Attributes:
        s: (M,) path parameter in [0, 1].
        t_s: (M,) time from the move's start [s].
        q_leg_rad, qd_leg_rad_s, qdd_leg_rad_s2: (M, n) the limb's joints [rad, rad/s, rad/s²].
        q_arm_rad: (M, 7) the measurer's joints [rad], continuous.
    """

    s: np.ndarray
    t_s: np.ndarray
    q_leg_rad: np.ndarray
    qd_leg_rad_s: np.ndarray
    qdd_leg_rad_s2: np.ndarray
    q_arm_rad: np.ndarray


@dataclass(frozen=True, eq=False)
class TimedMove:
    """One move: its path and time law (see the module docstring).

    Attributes:
        q_from_rad, q_to_rad: (n,) the limb's poses at both ends [rad].
        psi_from_rad: the elbow angle at the start [rad]; dpsi_rad its planned change;
            bend_rad the bend of its path (:func:`~optcal.planners.session.transition_check.elbow_path`).
        law: the move's time law (one move) of the pace u.
        pace: u(s) (:class:`Pace`).
    """

    q_from_rad: np.ndarray
    q_to_rad: np.ndarray
    psi_from_rad: float
    dpsi_rad: float
    bend_rad: float
    law: TimeLaw
    pace: Pace

    def s_at(self, t_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, ṡ, s̈)`` (M,) at times ``t_s`` (M,) from the move's start [1, 1/s, 1/s²]."""
        t = np.asarray(t_s, dtype=float)
        u, ud, udd = self.law.sample(np.zeros(t.size, int), t)
        s, g1, g2 = self.pace.s_of_u(u)
        return s, g1 * ud, g2 * ud**2 + g1 * udd

    def time_at(self, s: npt.ArrayLike) -> np.ndarray:
        """Times (M,) from the move's start [s] at which it passes path parameters s (M,)."""
        u = self.pace.u_of_s(s)
        return self.law.time_at(np.zeros(u.size, int), u)

    @property
    def duration_s(self) -> float:
        return float(self.law.duration_s[0])

    def limb_at(self, t_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The limb's ``(q, qd, qdd)`` (M, n) [rad, rad/s, rad/s²] at times ``t_s`` (M,) from the move's start."""
        s, sd, sdd = self.s_at(t_s)
        dq = self.q_to_rad - self.q_from_rad
        return self.q_from_rad + s[:, None] * dq, sd[:, None] * dq, sdd[:, None] * dq

    def elbow_at(self, t_s: npt.ArrayLike) -> np.ndarray:
        """The planned elbow angle (M,) [rad] at times ``t_s`` (M,) from the move's start."""
        s = self.s_at(t_s)[0]
        return elbow_path(self.psi_from_rad, self.dpsi_rad, self.bend_rad, s)


def _laws(session: SessionArm, sub: Paths, m: np.ndarray) -> tuple[TimeLaw, list[Pace]]:
    """The time laws of the T moves and each move's pace, from its path on a grid ``_FINE`` times finer
    than the check's (every move's grid solved and every law found in one batch: a row's numbers do not
    depend on the others)."""
    fine = _FINE * (np.asarray(m, int) - 1) + 1
    _, _, q_leg, q_arm = path_points(session, *sub, m=fine)
    q_all = np.concatenate([q_leg, q_arm], axis=1)
    acc = session.acceleration_rad_s2
    if acc is None:  # speed-only: a law whose accelerations are effectively unbounded
        acc = np.full(q_all.shape[1], 1e12)
    paces, d1s, d2s = [], [], []
    for a, b in zip(np.cumsum(fine) - fine, np.cumsum(fine), strict=True):
        q = q_all[a:b]
        pace = Pace.of(q, session.speed_rad_s)
        du = np.diff(pace.u_grid)
        dq_du = np.diff(q, axis=0) / du[:, None]  # on the segments
        d2 = np.diff(dq_du, axis=0) / (0.5 * (du[1:] + du[:-1]))[:, None]
        d1s.append(_MARGIN * np.abs(dq_du).max(axis=0))
        d2s.append(_MARGIN * (np.abs(d2).max(axis=0) if d2.size else np.zeros(q.shape[1])))
        paces.append(pace)
    return time_law(np.stack(d1s), np.stack(d2s), session.speed_rad_s, acc), paces


def timed_moves(
    session: SessionArm,
    qa_leg: npt.ArrayLike,
    qb_leg: npt.ArrayLike,
    psi_a: npt.ArrayLike,
    psi_b: npt.ArrayLike,
    verdict: TransitionCheck,
) -> list[tuple[TimedMove, Waypoints] | None]:
    """The feasible moves of a verdict of :func:`~optcal.planners.session.transition_check.check_transitions`
    on the same inputs, timed: a list of T ``(TimedMove, Waypoints)`` (None where infeasible)."""
    qa, qb = np.atleast_2d(np.asarray(qa_leg, float)), np.atleast_2d(np.asarray(qb_leg, float))
    psi_from = np.asarray(psi_a, float).reshape(-1)
    dpsi = elbow_change_rad(psi_from, np.asarray(psi_b, float).reshape(-1))
    bend = np.zeros(qa.shape[0]) if verdict.bend_rad is None else verdict.bend_rad
    out: list[tuple[TimedMove, Waypoints] | None] = [None] * qa.shape[0]
    ok = np.flatnonzero(verdict.ok)
    if ok.size == 0:
        return out
    m = verdict.n_waypoints[ok]
    laws, paces = _laws(session, (qa[ok], qb[ok], psi_from[ok], dpsi[ok], bend[ok]), m)
    moves = [TimedMove(qa[t], qb[t], float(psi_from[t]), float(dpsi[t]), float(bend[t]), _one(laws, k), pace)
             for k, (t, pace) in enumerate(zip(ok, paces, strict=True))]
    for t, move, way in zip(ok, moves, _waypoints(session, m, moves, laws), strict=True):
        out[t] = (move, way)
    return out


def _one(laws: TimeLaw, k: int) -> TimeLaw:
    """Move ``k``'s law alone."""
    return TimeLaw(laws.rate_1_s[k:k + 1], laws.acceleration_1_s2[k:k + 1], laws.accel_time_s[k:k + 1],
                   laws.duration_s[k:k + 1])


def _waypoints(session: SessionArm, m: np.ndarray, moves: list[TimedMove], laws: TimeLaw) -> list[Waypoints]:
    """Each move's waypoints: the check's grid of m (len(moves),) points plus the law's phase ends, timed,
    with the limb's rates and the measurer's joints (the times and the measurer's IK of every move in
    one batch: an element's numbers do not depend on the others)."""
    s_all = []
    for move, mm in zip(moves, m, strict=True):
        grid = np.linspace(0.0, 1.0, int(mm))
        s_all.append(np.unique(np.concatenate([grid, move.pace.s_of_u(move.law.breakpoints(0))[0]])))
    which = np.repeat(np.arange(len(moves)), [s.size for s in s_all])
    t_all = laws.time_at(which, np.concatenate([move.pace.u_of_s(s) for move, s in zip(moves, s_all, strict=True)]))
    parts = []
    for k, (move, s) in enumerate(zip(moves, s_all, strict=True)):
        t = t_all[which == k]
        t[0], t[-1] = 0.0, move.duration_s  # exactly at rest at both ends (u(1) may round below 1)
        keep = np.concatenate([[True], np.diff(t) > _MIN_DT_S])
        keep[-1] = True
        if keep.sum() > 1 and t[-1] - t[keep][-2] <= _MIN_DT_S:  # the end wins over a point just before it
            keep[np.flatnonzero(keep)[-2]] = False
        s, t = s[keep], t[keep]
        q, qd, qdd = move.limb_at(t)
        q = move.q_from_rad + s[:, None] * (move.q_to_rad - move.q_from_rad)  # exactly the checked points
        psi = elbow_path(move.psi_from_rad, move.dpsi_rad, move.bend_rad, s)
        parts.append((s, t, q, qd, qdd, psi))
    q_arm = session.solve(np.concatenate([p[2] for p in parts]), np.concatenate([p[5] for p in parts]))
    stops = np.cumsum([p[0].size for p in parts])
    return [Waypoints(s, t, q, qd, qdd, q_arm[b - s.size : b]) for (s, t, q, qd, qdd, _), b in zip(parts, stops, strict=True)]


@dataclass(frozen=True, eq=False)
class SessionMotion:
    """The session at any instant: its moves in order, at rest between them (measuring or passing a via-pose).

    Attributes:
        session_arm: the measurer on the session's branch (its IK gives the measurer's joints).
        start_s: (P,) when each move starts [s from the session's start].
        moves: P :class:`TimedMove` in order.
        total_s: the session's end [s].
        waypoints: P :class:`Waypoints`, one per move (times from its start).
    """

    session_arm: SessionArm
    start_s: np.ndarray
    moves: tuple[TimedMove, ...]
    total_s: float
    waypoints: tuple[Waypoints, ...] = ()

    def at(self, t_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(q_leg, qd_leg, qdd_leg, q_arm)`` at times ``t_s`` (M,) [s]: (M, n) ×3 [rad, rad/s, rad/s²]
        and (M, 7) [rad], the measurer at its planned elbow angle."""
        t = np.asarray(t_s, dtype=float)
        n = self.moves[0].q_from_rad.size
        q, qd, qdd = np.empty((t.size, n)), np.zeros((t.size, n)), np.zeros((t.size, n))
        psi = np.empty(t.size)
        k = np.clip(np.searchsorted(self.start_s, t, side="right") - 1, 0, len(self.moves) - 1)
        for p in np.unique(k):
            rows = k == p
            move = self.moves[p]
            local = t[rows] - self.start_s[p]
            q[rows], qd[rows], qdd[rows] = move.limb_at(local)
            psi[rows] = move.elbow_at(local)
        return q, qd, qdd, self.session_arm.solve(q, psi)
