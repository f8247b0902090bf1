"""Transition checks shared between the cores: the moves split, the same verdicts.

A move's verdict does not depend on the moves checked with it (every waypoint is a
row of its own; :mod:`.path_check`), so T moves can be checked in parts, one part a
core (:mod:`optcal.forked_calls`: forked workers, the values pickled back), and the
parts' verdicts put back in the moves' order: the same numbers, bit for bit, as one
:func:`~optcal.planners.session.transition_check.check_transitions` of them all
(``tests/test_split_checks.py`` holds them against each other). On one core, or for
fewer than :data:`MIN_SPLIT` moves, it is that one call.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np

import optcal.forked_calls as forked_calls
from optcal.planners.session.session_arm import SessionArm
from optcal.planners.session.timed_move import TimedMove, Waypoints, timed_moves
from optcal.planners.session.transition_check import TransitionCheck, check_transitions

__all__ = ["MIN_SPLIT", "MIN_TIMED", "check_beside", "check_split", "joined_checks", "parts_of", "timed_split"]

T = TypeVar("T")

MIN_SPLIT = 64
"""Moves below which a check is not split (forking a worker costs ~10 ms, a move ~2 ms)."""

MIN_TIMED = 16
"""Moves below which a check and its timing are not split (a move checked over the band and timed ~10 ms)."""


def parts_of(T: int, parts: int) -> list[np.ndarray]:
    """The moves 0..T-1 dealt round into ``parts`` parts (each a mix of short and long moves)."""
    return [np.arange(p, T, parts) for p in range(parts) if p < T]


def joined_checks(parts: Sequence[np.ndarray], checks: Sequence[TransitionCheck]) -> TransitionCheck:
    """One verdict of the moves of ``parts`` (indices covering 0..T-1 once) from their parts' verdicts."""
    at = np.argsort(np.concatenate(parts), kind="stable")
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(TransitionCheck):
        values = [getattr(c, f.name) for c in checks]
        if f.name == "n_points_checked":
            fields[f.name] = int(sum(values))
        elif values[0] is None:
            fields[f.name] = None
        else:
            fields[f.name] = np.concatenate(values)[at]
    return TransitionCheck(**fields)


def check_split(
    arm: SessionArm, qa: np.ndarray, qb: np.ndarray, psi_a: np.ndarray, psi_b: np.ndarray, cores: int | None = None
) -> TransitionCheck:
    """:func:`check_transitions` of T moves (T, n), the moves shared between ``cores`` processes (default:
    every available core) where there are at least :data:`MIN_SPLIT`: the same verdict."""
    return check_beside(arm, qa, qb, psi_a, psi_b, None, cores)[0]


def check_beside(
    arm: SessionArm, qa: np.ndarray, qb: np.ndarray, psi_a: np.ndarray, psi_b: np.ndarray,
    beside: Callable[[], T] | None, cores: int | None = None,
) -> tuple[TransitionCheck, T | None]:
    """``(verdict, beside())``: :func:`check_split`, the call ``beside`` (independent work, or None) run
    first, the moves then shared in more parts (the cores stay busy to the end)."""
    T_ = int(np.shape(qa)[0])
    cores = forked_calls.available_cores() if cores is None else cores
    if not forked_calls.will_fork(cores) or T_ < MIN_SPLIT:
        return check_transitions(arm, qa, qb, psi_a, psi_b), None if beside is None else beside()
    parts = parts_of(T_, cores if beside is None else 2 * cores)
    calls: list[Callable[[], Any]] = [] if beside is None else [beside]
    calls += [lambda p=p: check_transitions(arm, qa[p], qb[p], psi_a[p], psi_b[p]) for p in parts]
    values = forked_calls.call_all(calls, cores)
    return joined_checks(parts, values[len(calls) - len(parts) :]), None if beside is None else values[0]


def timed_split(
    arm: SessionArm, qa: np.ndarray, qb: np.ndarray, psi_a: np.ndarray, psi_b: np.ndarray, cores: int | None = None
) -> tuple[TransitionCheck, list[tuple[TimedMove, Waypoints] | None]]:
    """``(verdict, timed)``: :func:`check_transitions` of T moves and their :func:`timed_moves`, the moves
    shared between ``cores`` processes (default: every available core) where there are at least
    :data:`MIN_TIMED`: the same verdict and the same timed moves (a move's law, waypoints and measurer
    joints do not depend on the other moves)."""
    T_ = int(np.shape(qa)[0])
    cores = forked_calls.available_cores() if cores is None else cores

    def timed(p: np.ndarray | slice) -> tuple[TransitionCheck, list[tuple[TimedMove, Waypoints] | None]]:
        v = check_transitions(arm, qa[p], qb[p], psi_a[p], psi_b[p])
        return v, timed_moves(arm, qa[p], qb[p], psi_a[p], psi_b[p], v)

    if not forked_calls.will_fork(cores) or T_ < MIN_TIMED:
        return timed(slice(None))
    parts = parts_of(T_, cores)
    done = forked_calls.call_all([lambda p=p: timed(p) for p in parts], cores)
    out: list[tuple[TimedMove, Waypoints] | None] = [None] * T_
    for p, (_, moves) in zip(parts, done, strict=True):
        for t, move in zip(p.tolist(), moves, strict=True):
            out[t] = move
    return joined_checks(parts, [v for v, _ in done]), out
