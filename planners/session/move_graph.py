"""The graph of a session's moves: every pair of nodes checked once, its connected groups, nodes changed.

Nodes are limb poses with the measurer's elbow angle there (home, the poses,
via-poses); an edge is a feasible move, weighted by its time law's duration
(moves are reversible: the same path backwards). The chainer builds the graph
once (:func:`move_times`; :func:`linked_groups` finds its groups alone for less
work), then repairs it node by node: another pose or another
elbow angle at a node (:func:`with_node_moved`), a via-pose added
(:func:`with_node_added`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from optcal.planners.session.leg_grids import GridStore, LegGrids
from optcal.planners.session.session_arm import SessionArm
from optcal.planners.session.split_checks import check_beside
from optcal.planners.session.transition_check import (
    TransitionCheck,
    bend_trials,
    check_transitions,
    elbow_change_rad,
)

__all__ = ["components", "linked_groups", "move_times", "move_times_beside", "with_node_added", "with_node_moved"]

T = TypeVar("T")

_CHUNK = 2  # straight moves checked at a time, per node: the shortest first (they link most groups)


def move_times(
    arm: SessionArm, q_nodes: np.ndarray, psi: np.ndarray
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, TransitionCheck]]:
    """All moves between N nodes: duration (N, N) [s] (inf: infeasible) and ``(i, j, verdict)`` of the pairs
    (the moves shared between the cores: :func:`~optcal.planners.session.split_checks.check_split`)."""
    return move_times_beside(arm, q_nodes, psi, None)[0]


def move_times_beside(
    arm: SessionArm, q_nodes: np.ndarray, psi: np.ndarray, beside: Callable[[], T] | None
) -> tuple[tuple[np.ndarray, tuple[np.ndarray, np.ndarray, TransitionCheck]], T | None]:
    """``(move_times(...), beside())``: the call ``beside`` run beside the moves' checks, on another core
    (:func:`~optcal.planners.session.split_checks.check_beside`)."""
    N = q_nodes.shape[0]
    i, j = np.triu_indices(N, 1)
    v, value = check_beside(arm, q_nodes[i], q_nodes[j], psi[i], psi[j], beside)
    D = np.full((N, N), np.inf)
    D[i, j] = D[j, i] = v.duration_s
    np.fill_diagonal(D, 0.0)
    return (D, (i, j, v)), value


def components(adjacent: np.ndarray) -> np.ndarray:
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
            frontier = [int(n) for n in nxt]
    return label


def linked_groups(
    arm: SessionArm, q_nodes: np.ndarray, psi: np.ndarray, store: GridStore | None = None,
    node_keys: np.ndarray | None = None,
) -> np.ndarray:
    """``components(np.isfinite(move_times(arm, q_nodes, psi)[0]))`` for less work: the same label (N,)
    (the least node of each group), checking only the moves that can still join two groups.
    ``store``, ``node_keys`` (N,): the limb's side of the moves' grids kept with other checks' (the
    branch ranking's, of the same nodes: :class:`~optcal.planners.session.leg_grids.GridStore`),
    the nodes' keys there (below 2**31; a move's key is made of its ends').

    A move between nodes of one group changes no group, so it is left out: the straight paths of the
    moves in batches, the shortest first, then each bend on the moves still between groups (:func:`~optcal.planners.session.transition_check.bend_trials`).
    """
    N = q_nodes.shape[0]
    label = np.arange(N)
    i, j = np.triu_indices(N, 1)
    if i.size == 0:
        return label
    by_length = np.argsort(np.abs(q_nodes[i] - q_nodes[j]).max(axis=1), kind="stable")
    chunks = [by_length[k : k + _CHUNK * N] for k in range(0, i.size, _CHUNK * N)]
    keys = np.arange(N, dtype=np.int64) if node_keys is None else np.asarray(node_keys, np.int64)
    grids = LegGrids(arm, q_nodes[i], q_nodes[j], store=store, keys=(keys[i] << 32) + keys[j])
    trials = bend_trials(arm, q_nodes[i], q_nodes[j], psi[i], elbow_change_rad(psi[i], psi[j]),
                         lambda left: label[i[left]] != label[j[left]], first=chunks, only_ok=True, grids=grids)
    for _, tried, v, _ in trials:
        for a, b in zip(i[tried[v.ok]], j[tried[v.ok]], strict=True):
            la, lb = label[a], label[b]
            if la != lb:
                label[label == max(la, lb)] = min(la, lb)
    return label


def _row(arm: SessionArm, Q: np.ndarray, P: np.ndarray, i: int, others: np.ndarray) -> np.ndarray:
    v = check_transitions(arm, np.repeat(Q[i][None], others.size, 0), Q[others], np.full(others.size, P[i]), P[others])
    return v.duration_s


def with_node_moved(
    arm: SessionArm, Q: np.ndarray, P: np.ndarray, D: np.ndarray, i: int, q_new: npt.ArrayLike, psi_new: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Q, P, D)`` with node i at another pose or elbow angle, its moves recomputed."""
    Q, P, D = Q.copy(), P.copy(), D.copy()
    Q[i], P[i] = q_new, psi_new
    others = np.delete(np.arange(Q.shape[0]), i)
    D[i, others] = D[others, i] = _row(arm, Q, P, i, others)
    return Q, P, D


def with_node_added(
    arm: SessionArm,
    Q: np.ndarray,
    P: np.ndarray,
    D: np.ndarray,
    q_new: npt.ArrayLike,
    psi_new: float,
    times: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Q, P, D)`` with one more node (last), its moves recomputed (or ``times`` (N,) given)."""
    N = Q.shape[0]
    Q2, P2 = np.vstack([Q, np.asarray(q_new)[None]]), np.concatenate([P, [psi_new]])
    D2 = np.full((N + 1, N + 1), np.inf)
    D2[:N, :N] = D
    D2[N, :N] = D2[:N, N] = _row(arm, Q2, P2, N, np.arange(N)) if times is None else times
    D2[N, N] = 0.0
    return Q2, P2, D2
