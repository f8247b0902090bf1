"""The measuring order of least estimated session time, over feasible transitions only.

Node 0 is home, nodes 1..k the poses, further nodes optional via-poses;
``duration_s[i, j]`` the least time of the move i -> j (``inf`` where the move
is infeasible). A move that is infeasible directly may pass other nodes
(home, a via-pose, a pose measured at another time): each move of the tour
takes the quickest chain of feasible moves (shortest paths, Floyd-Warshall).
The session is the closed tour home -> poses -> home of
least total time (the dwell per measurement is the same for every order):
nearest neighbour from home, improved by 2-opt (segment reversal) and
or-opt (moving one pose) until no move shortens it. Moves that stay
infeasible cost :data:`INFEASIBLE_S` each, so the search first removes them
and then shortens the feasible tour.

A session that ends elsewhere than it starts (a resumed one: from where the
robots stand to where the session began) names its end node: the tour is then
the open path start -> poses -> end (the closing move end -> start costs
nothing, every other move into the start is forbidden; moves are reversible,
so segment reversals stay exact).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["INFEASIBLE_S", "SessionOrder", "session_order", "shortest_moves", "shortest_path", "tour_time"]

INFEASIBLE_S = 1e7
"""Cost [s] of an infeasible move in the search (larger than any feasible session)."""


@dataclass(frozen=True)
class SessionOrder:
    """A tour of the poses from home back to home.

    Attributes:
        order: (k,) pose indices (0-based, into the k poses) in measuring order.
        paths: k + 1 tuples of nodes, one per move (home -> order[0], ..., order[-1] -> home),
            ends included; more than two nodes where the move passes others (via-poses); k
            tuples for a session with an end node (the last ends there).
        move_time_s: total time of the moves [s] (inf if some move is infeasible).
        infeasible: (i, j) node pairs (0 = home, pose p = p + 1) of moves no chain makes feasible.
    """

    order: np.ndarray
    paths: tuple[tuple[int, ...], ...]
    move_time_s: float
    infeasible: tuple[tuple[int, int], ...]

    @property
    def feasible(self) -> bool:
        return not self.infeasible


def shortest_moves(duration_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Least times (N, N) [s] over chains of feasible moves, and next hops (N, N) (Floyd-Warshall)."""
    E = np.array(duration_s, dtype=float)
    N = E.shape[0]
    np.fill_diagonal(E, 0.0)
    nxt = np.tile(np.arange(N), (N, 1))
    for k in range(N):
        via = E[:, k, None] + E[None, k, :]
        better = via < E - 1e-12
        E = np.where(better, via, E)
        nxt = np.where(better, nxt[:, k, None], nxt)
    return E, nxt


def shortest_path(nxt: np.ndarray, i: int, j: int) -> tuple[int, ...]:
    """The nodes (i, …, j) of the quickest chain from i to j, from the next hops of :func:`shortest_moves`."""
    out = [i]
    while out[-1] != j:
        out.append(int(nxt[out[-1], j]))
    return tuple(out)


def tour_time(duration_s: np.ndarray, order: npt.ArrayLike) -> float:
    """Total move time [s] of the tour home -> order -> home (inf if a move is infeasible)."""
    E, _ = shortest_moves(duration_s)
    path = np.concatenate([[0], np.asarray(order) + 1, [0]])
    return float(E[path[:-1], path[1:]].sum())


def _nearest_neighbour(C: np.ndarray) -> list[int]:
    n = C.shape[0]
    left = set(range(1, n))
    tour, here = [0], 0
    while left:
        cand = np.array(sorted(left))
        j = int(cand[np.argmin(C[here, cand])])
        tour.append(j)
        left.remove(j)
        here = j
    return tour


def _improve(C: np.ndarray, tour: list[int], max_passes: int) -> list[int]:
    """2-opt and or-opt on the closed tour (node 0 first, the return to 0 implicit)."""
    t = np.array(tour + [0])
    for _ in range(max_passes):
        improved = False
        n = len(t) - 1
        for i in range(1, n):  # reverse t[i:j+1]
            a, b = t[i - 1], t[i]
            c = t[i + 1 : n]
            d = t[i + 2 : n + 1]
            if c.size == 0:
                continue
            delta = C[a, b] + C[c, d] - C[a, c] - C[b, d]
            j = int(np.argmax(delta))
            if delta[j] > 1e-9:
                t[i : i + j + 2] = t[i : i + j + 2][::-1]
                improved = True
        for i in range(1, n):  # move node t[i] to another place
            a, b, c = t[i - 1], t[i], t[i + 1]
            rest = np.concatenate([t[:i], t[i + 1 :]])
            gain = C[a, b] + C[b, c] - C[a, c]
            u, v = rest[:-1], rest[1:]
            cost = C[u, b] + C[b, v] - C[u, v]
            k = int(np.argmin(cost))
            if gain - cost[k] > 1e-9:
                t = np.concatenate([rest[: k + 1], [b], rest[k + 1 :]])
                improved = True
        if not improved:
            break
    return [int(x) for x in t[:-1]]


def session_order(
    duration_s: npt.ArrayLike,
    n_required: int | None = None,
    max_passes: int = 100,
    end: int | None = None,
    first: int | None = None,
) -> SessionOrder:
    """The tour of least estimated time over a (N, N) move-time matrix (node 0 = home).

    Nodes ``0 .. n_required - 1`` (default all) are visited; the others are via-poses moves may pass.
    ``end`` (a required node other than 0): the session ends there instead of returning home; it is
    then the last of :attr:`SessionOrder.order` and the last path ends at it. ``first``: the node
    visited first (the pose measured where the session is bolted up).
    """
    E, nxt = shortest_moves(duration_s)
    n = E.shape[0] if n_required is None else int(n_required)
    C = np.where(np.isfinite(E[:n, :n]), E[:n, :n], INFEASIBLE_S)
    if end is not None:
        C[:, 0] = 2 * INFEASIBLE_S  # no move back to the start but the free closing one
        C[end, 0] = 0.0
    if first is not None:
        C[0, :] = 2 * INFEASIBLE_S  # out of home only to the first pose
        C[0, first] = E[0, first] if np.isfinite(E[0, first]) else INFEASIBLE_S
    tour = _improve(C, _nearest_neighbour(C), max_passes)
    if first is not None and tour[1] != first:
        tour = [0, first, *[t for t in tour[1:] if t != first]]
    if end is not None and tour[-1] != end:  # the search keeps it last; a safeguard
        tour = [0, *[t for t in tour[1:] if t != end], end]
    ends = np.array(tour + ([] if end is not None else [0]))
    a, b = ends[:-1], ends[1:]
    bad = tuple((int(i), int(j)) for i, j in zip(a, b, strict=True) if not np.isfinite(E[i, j]))
    paths = tuple(
        shortest_path(nxt, int(i), int(j)) if np.isfinite(E[i, j]) else (int(i), int(j))
        for i, j in zip(a, b, strict=True)
    )
    return SessionOrder(np.array(tour[1:], int) - 1, paths, float(E[a, b].sum()), bad)
