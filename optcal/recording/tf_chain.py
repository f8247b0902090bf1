"""A transform between two frames of a recorded ``/tf`` tree: its edges found and composed over time.

``/tf`` holds each edge ``parent -> child`` of the tree as its own stamped
transform (the robot state publisher sends every moving joint's at once);
``/tf_static`` holds the fixed ones. The transform between two named frames is
the product of the edges on the path between them (an edge walked against its
direction inverted), at the stamps of the path's first moving edge; the other
moving edges are interpolated there (positions linearly, rotations by slerp),
as tf2 does.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from typing import TypeAlias

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from optcal.errors import DataError

__all__ = ["Edge", "compose_tf_path", "tf_path"]

Edge: TypeAlias = "tuple[str, str]"
"""A transform of the tree: ``(parent frame, child frame)``."""


def tf_path(edges: Iterable[Edge], parent: str, child: str, topic: str) -> list[tuple[Edge, bool]]:
    """The edges from ``parent`` to ``child``: ``[((parent, child) of the edge, walked forward)]``."""
    neighbours: dict[str, list[tuple[str, Edge, bool]]] = {}
    for a, b in edges:
        neighbours.setdefault(a, []).append((b, (a, b), True))
        neighbours.setdefault(b, []).append((a, (a, b), False))
    for frame in (parent, child):
        if frame not in neighbours:
            frames = ", ".join(sorted(neighbours)) or "none"
            raise DataError(
                f"frame '{frame}' of [recording] measurer_tf is not in {topic}; its frames: {frames}"
            )
    came: dict[str, tuple[str, Edge, bool] | None] = {parent: None}
    todo = deque([parent])
    while todo:
        frame = todo.popleft()
        for nxt, edge, forward in neighbours[frame]:
            if nxt not in came:
                came[nxt] = (frame, edge, forward)
                todo.append(nxt)
    if child not in came:
        raise DataError(f"{topic} has no chain of transforms from '{parent}' to '{child}' (two separate trees)")
    path: list[tuple[Edge, bool]] = []
    frame = child
    while frame != parent:
        step = came[frame]
        if step is None:  # never: only the parent has no step before it
            break
        prev, edge, forward = step
        path.append((edge, forward))
        frame = prev
    return path[::-1]


def _matrices(values: np.ndarray) -> np.ndarray:
    """(N, 4, 4) of transforms ``x, y, z, qx, qy, qz, qw`` (N, 7)."""
    T = np.zeros((values.shape[0], 4, 4))
    T[:, :3, :3] = Rotation.from_quat(values[:, 3:7]).as_matrix()
    T[:, :3, 3] = values[:, :3]
    T[:, 3, 3] = 1.0
    return T


def _at(times: np.ndarray, stamps: np.ndarray, values: np.ndarray) -> np.ndarray:
    """One moving edge's transforms (N, 4, 4) at ``times`` (within its stamps' range)."""
    order = np.argsort(stamps, kind="stable")
    stamps, values = stamps[order], values[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0])
    stamps, values = stamps[keep], values[keep]
    if stamps.size == 1:
        return np.broadcast_to(_matrices(values), (times.size, 4, 4)).copy()
    T = np.zeros((times.size, 4, 4))
    T[:, :3, :3] = Slerp(stamps, Rotation.from_quat(values[:, 3:7]))(times).as_matrix()
    T[:, :3, 3] = np.stack([np.interp(times, stamps, values[:, k]) for k in range(3)], axis=1)
    T[:, 3, 3] = 1.0
    return T


def compose_tf_path(
    path: Sequence[tuple[Edge, bool]],
    moving: Mapping[Edge, tuple[np.ndarray, np.ndarray]],
    static: Mapping[Edge, np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """``(stamps (N,) [s], T_parent_child (N, 4, 4))`` along ``path`` (:func:`tf_path`).

    ``moving``: edge -> ``(stamps (m,) [s], values (m, 7))`` from ``/tf``; ``static``:
    edge -> (7,) from ``/tf_static``. The stamps are the first moving edge's, within
    every other moving edge's range (a static-only path has the one stamp 0).
    """
    dynamic = [edge for edge, _ in path if edge in moving]
    if dynamic:
        times = np.unique(moving[dynamic[0]][0])
        for edge in dynamic[1:]:
            s = moving[edge][0]
            times = times[(times >= s.min()) & (times <= s.max())]
    else:
        times = np.zeros(1)
    T = np.broadcast_to(np.eye(4), (times.size, 4, 4)).copy()
    for edge, forward in path:
        if edge in moving:
            E = _at(times, *moving[edge])
        else:
            E = np.broadcast_to(_matrices(np.asarray(static[edge])[None]), (times.size, 4, 4))
        if not forward:
            E = np.linalg.inv(E)
        T = T @ E
    return times, T
