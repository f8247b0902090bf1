"""The time law of a move: when the robots pass each point of a path, within both robots' speed and acceleration limits.

A move follows a geometric path ``q(s)``, ``s`` in [0, 1], of every joint of
both robots (the limb's straight line in its joint space and the measurer's
continuous IK along it). One scalar law ``s(t)`` times it, so all joints are
synchronised: they start, cruise and stop together. The law is a smooth
trapezoid of the path rate ``ṡ``:

- **accelerate** for ``T_a = 3 V / (2 A)``: ``s̈ = 4 A τ (1 - τ)``, ``τ = t / T_a``
  (zero acceleration at both ends of the phase; ``s`` a quartic in ``t``);
- **cruise** at ``ṡ = V`` (``s`` linear in ``t``);
- **decelerate**, the mirror image of the first phase.

So the velocity and the acceleration are zero at both ends of every move (a
robot stands still while it is measured), and on each phase ``s(t)`` is a
polynomial of degree at most 4: a quintic through the positions, velocities
and accelerations at the phase ends (what a ROS 2 ``joint_trajectory_controller``
plays, :mod:`optcal.planners.session.controller_interpolation`) reproduces it
exactly. A move too short to reach ``V`` accelerates and decelerates at once
(peak rate ``sqrt(2 A / 3)``).

Joint ``j`` moves at ``q̇_j = q'_j(s) ṡ`` and accelerates at ``q̈_j = q''_j(s) ṡ² +
q'_j(s) s̈`` (``'`` = d/ds). With ``d1_j = max |q'_j|`` and ``d2_j = max |q''_j|``
over the path, the limits hold when ``d1_j V <= v_j`` and ``d2_j V² + d1_j A <=
a_j``; :func:`time_law` picks the ``(V, A)`` of least duration that keeps both
for every joint (the limb's ``q''`` is zero: its line is straight). The
bounds are conservative where ``q'`` and ``q''`` peak apart.

Public API (used by the session, the simulated recording and the rehearsal)::

    law = time_law(d1, d2, speed_rad_s, acceleration_rad_s2)   # T moves at once
    s, sd, sdd = law.sample(move_index, t_s)                   # at any times
    t = law.time_at(move_index, s)                             # inverse: when s is passed
    law.duration_s, law.breakpoints(move_index)                # phase ends, in s
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError

__all__ = ["TimeLaw", "path_derivative_bounds", "speed_only_duration", "time_law"]

_V_GRID = np.geomspace(1e-3, 1.0, 97)  # candidate peak rates, as fractions of the largest the speeds allow
_CHUNK = 256  # moves per candidate batch in time_law
_BISECTION_STEPS = 60  # time_at: enough for double precision on any move shorter than a day


@dataclass(frozen=True)
class TimeLaw:
    """The time laws ``s(t)`` of T moves (see the module docstring).

    Attributes:
        rate_1_s: (T,) peak path rate V [1/s] (cruise speed of ``s``).
        acceleration_1_s2: (T,) peak path acceleration A [1/s²].
        accel_time_s: (T,) duration of the accelerating phase ``T_a`` [s] (0 for a move of length 0).
        duration_s: (T,) duration of the move [s] (0 for a move of length 0).
    """

    rate_1_s: np.ndarray
    acceleration_1_s2: np.ndarray
    accel_time_s: np.ndarray
    duration_s: np.ndarray

    @property
    def n_moves(self) -> int:
        return int(self.duration_s.size)

    def breakpoints(self, move: int) -> np.ndarray:
        """Path parameters (2,) where move ``move`` ends accelerating and starts decelerating (equal: no cruise)."""
        s_a = 0.5 * self.rate_1_s[move] * self.accel_time_s[move]
        return np.array([s_a, 1.0 - s_a]) if self.duration_s[move] > 0 else np.array([0.0, 1.0])

    def sample(self, move: npt.ArrayLike, t_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, ṡ, s̈)`` (M,) of moves ``move`` (M,) at times ``t_s`` (M,) from each move's start [s].

        Before the start the law holds ``s = 0``, after the end ``s = 1`` (at rest).
        """
        k = np.broadcast_to(np.asarray(move, dtype=int), np.shape(t_s))
        t = np.asarray(t_s, dtype=float)
        V, A, Ta, T = self.rate_1_s[k], self.acceleration_1_s2[k], self.accel_time_s[k], self.duration_s[k]
        moving = T > 0
        t = np.clip(t, 0.0, np.where(moving, T, 0.0))
        late = t > 0.5 * T  # the second half mirrors the first
        u = np.where(late, T - t, t)
        with np.errstate(invalid="ignore", divide="ignore"):
            tau = np.where(moving, np.minimum(u / np.where(moving, Ta, 1.0), 1.0), 0.0)
        s_acc = A * Ta**2 * (2.0 * tau**3 / 3.0 - tau**4 / 3.0)
        sd_acc = A * Ta * (2.0 * tau**2 - 4.0 * tau**3 / 3.0)
        sdd_acc = 4.0 * A * tau * (1.0 - tau)
        cruise = u > Ta
        s_half = np.where(cruise, 0.5 * V * Ta + V * (u - Ta), s_acc)
        sd = np.where(cruise, V, sd_acc)
        sdd = np.where(cruise, 0.0, sdd_acc)
        s = np.where(late, 1.0 - s_half, s_half)
        sdd = np.where(late, -sdd, sdd)
        s = np.where(moving, s, np.where(np.asarray(t_s) > 0, 1.0, 0.0))
        return s, np.where(moving, sd, 0.0), np.where(moving, sdd, 0.0)

    def time_at(self, move: npt.ArrayLike, s: npt.ArrayLike) -> np.ndarray:
        """Times (M,) [s] from each move's start at which moves ``move`` (M,) pass ``s`` (M,) in [0, 1]."""
        k = np.broadcast_to(np.asarray(move, dtype=int), np.shape(s))
        target = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        lo, hi = np.zeros(target.shape), self.duration_s[k].astype(float).copy()
        for _ in range(_BISECTION_STEPS):  # s(t) increases strictly on (0, T): bisection is exact enough
            mid = 0.5 * (lo + hi)
            below = self.sample(k, mid)[0] < target
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        return np.where(target >= 1.0, self.duration_s[k], 0.5 * (lo + hi))


def _duration(V: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(V', T_a, T)`` of the profile asked for peak rate V and peak acceleration A (no cruise: V' < V)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        V = np.minimum(V, np.sqrt(2.0 * A / 3.0))  # 2 s_a = 3 V² / (2 A) <= 1
        Ta = 1.5 * V / A
        T = Ta + 1.0 / V
    return V, Ta, T


def _least_time(d1: np.ndarray, d2: np.ndarray, v: np.ndarray, a: np.ndarray) -> list[np.ndarray]:
    """``(V', A, T_a, T)`` of least T per move over the candidate peak rates (a chunk of moves)."""
    moving = np.any(d1 > 0, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        v_cap = np.min(np.where(d1 > 0, v / d1, np.inf), axis=1)  # the speeds' largest rate
        a_cap = np.min(np.where(d2 > 0, np.sqrt(a / d2), np.inf), axis=1)  # beyond: no acceleration left
        cap = np.where(moving, np.minimum(v_cap, a_cap), 1.0)
        V = cap[:, None] * _V_GRID[None, :]  # (T, K) candidates
        room = (a[None, :, None] - d2[:, :, None] * V[:, None, :] ** 2) / d1[:, :, None]  # (T, J, K)
        A = np.min(np.where(d1[:, :, None] > 0, room, np.inf), axis=1)
    A = np.where(A > 0, A, np.nan)
    Vp, Ta, T = _duration(V, A)
    T = np.where(np.isfinite(T), T, np.inf)
    best = np.argmin(T, axis=1)
    rows = np.arange(d1.shape[0])
    return [x[rows, best] for x in (Vp, A, Ta, T)]


def time_law(
    d1: npt.ArrayLike, d2: npt.ArrayLike, speed_rad_s: npt.ArrayLike, acceleration_rad_s2: npt.ArrayLike
) -> TimeLaw:
    """The time laws of least duration of T moves within the speed and acceleration limits.

    Args:
        d1: (T, J) ``max |dq_j/ds|`` over each move's path [rad] (0: joint j does not move).
        d2: (T, J) ``max |d²q_j/ds²|`` [rad] (0 for a straight joint-space line).
        speed_rad_s: (J,) usable speed of each joint [rad/s], > 0.
        acceleration_rad_s2: (J,) usable acceleration of each joint [rad/s²], > 0.
    """
    d1, d2 = np.atleast_2d(np.asarray(d1, dtype=float)), np.atleast_2d(np.asarray(d2, dtype=float))
    v, a = np.asarray(speed_rad_s, dtype=float), np.asarray(acceleration_rad_s2, dtype=float)
    if d1.shape != d2.shape or d1.shape[1:] != v.shape or v.shape != a.shape:
        raise ArgumentError("d1", f"d1 {d1.shape}, d2 {d2.shape} must be (T, J) for J = {v.size} limits")
    if np.any(~(v > 0)) or np.any(~(a > 0)) or np.any(d1 < 0) or np.any(d2 < 0):
        raise ArgumentError("speed_rad_s", "the limits must be > 0 and the path bounds >= 0")
    moving = np.any(d1 > 0, axis=1)
    out = [np.zeros(d1.shape[0]) for _ in range(4)]
    for start in range(0, d1.shape[0], _CHUNK):  # (chunk, J, K) candidates at a time
        sl = slice(start, start + _CHUNK)
        for x, y in zip(out, _least_time(d1[sl], d2[sl], v, a), strict=True):
            x[sl] = y
    return TimeLaw(*(np.where(moving, x, 0.0) for x in out))


def path_derivative_bounds(q_grid: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``(max |q'|, max |q''|)`` (J,) of a path sampled on a uniform grid of step ``h`` in s (M, J).

    First differences between neighbours and second differences at interior points; exact
    for a straight line. Use a grid fine enough (and, for guarantees, a margin) for curved paths.
    """
    q = np.asarray(q_grid, dtype=float)
    if q.shape[0] < 2:
        return np.zeros(q.shape[1]), np.zeros(q.shape[1])
    d1 = np.abs(np.diff(q, axis=0)).max(axis=0) / h
    d2 = np.abs(np.diff(q, n=2, axis=0)).max(axis=0) / h**2 if q.shape[0] > 2 else np.zeros(q.shape[1])
    return d1, d2


def speed_only_duration(q_grid: np.ndarray, speed_rad_s: npt.ArrayLike) -> float:
    """The move's least time [s] under the speed limits alone (every step at the slowest joint's
    speed, no acceleration phases): the model before the time law, for comparison."""
    dq = np.abs(np.diff(np.asarray(q_grid, dtype=float), axis=0))
    return float((dq / np.asarray(speed_rad_s, dtype=float)).max(axis=1).sum()) if dq.size else 0.0
