"""Repairs of a chain of moves: via-poses, other elbow angles, swapped poses, and dropped ones.

:class:`ChainState` is a design being chained: its nodes (home, an end where a
resumed session ends elsewhere, the design's poses, via-poses), the elbow angle
at each, and the move graph between them (:mod:`.move_graph`). When a move that
the tour needs links no chain of feasible moves, the chainer tries, cheapest
and least costly in information first:

1. a **via-pose**: a pool pose near the gap that links both sides (not measured);
2. **another elbow angle** at the pose left out (the elbow table's other usable
   angles, spread over the turn);
3. a **swap**: the pool candidate that keeps the most log det among those that
   chain (rank-one updates), in batches, at least ``[plan] min_separation_deg``
   from the design's other poses;
4. as a last resort, **dropping** the pose: a shorter session, its D-efficiency
   lost stated.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

import optcal.forked_calls as forked_calls
from optcal.planners.design.swap_ranking import swap_ranking
from optcal.planners.session.elbow_states import ElbowTable, elbow_table, pose_states, states_at
from optcal.planners.session.move_graph import with_node_added, with_node_moved
from optcal.planners.session.session_arm import SessionArm
from optcal.planners.session.transition_check import check_transitions, linked_any

__all__ = ["ChainState"]

SWAP_BATCH = 48  # pool candidates (best log det first) checked at a time per swap
SWAP_CANDIDATES = 192  # pool candidates tried per swap at most
_SWAP_TRIES = 4  # candidates of a batch checked over the elbow band (those that link without it)
VIA_CANDIDATES = 16  # pool poses (nearest the gap's midpoint first) tried as a via-pose
_VIA_TARGETS = 4  # nodes of each side of the gap (nearest its midpoint) a via candidate must link
_VIA_TRIES = 3  # via candidates checked over the elbow band (the quickest links without it first)
ELBOW_ALTERNATIVES = 6  # other elbow angles tried at a pose that links nothing
_ELBOW_SPREAD_RAD = np.deg2rad(20.0)  # alternatives at least this far apart


def _rows(table: ElbowTable, n: int) -> ElbowTable:
    """The one-pose elbow table repeated for n rows (:func:`~optcal.planners.session.elbow_states.states_at`)."""
    return type(table)(
        table.psi_rad,
        np.repeat(table.ok, n, 0),
        np.repeat(table.margin_rad, n, 0),
        np.repeat(table.reason, n, 0),
        table.band_cells,
        np.repeat(table.why_none, n),
    )


def _batches(n: int) -> list[tuple[int, int]]:
    """``(start, stop)`` of the swap candidates' batches: the best few first, then :data:`SWAP_BATCH` at a time."""
    edges = [0, min(n, 8), *range(8 + SWAP_BATCH, n, SWAP_BATCH), n]
    return [(a, b) for a, b in itertools.pairwise(edges) if b > a]


def _logdet(F: np.ndarray) -> float:
    sign, val = np.linalg.slogdet(F)
    return float(val) if sign > 0 else float("-inf")


@dataclass
class ChainState:
    """A design being chained (mutable: the repairs change it; see the module docstring).

    Attributes:
        arm: the measurer on the session's branch (band-free: the move graph's checks).
        q_pool: (M, n) the pool [rad]; blocks (M, r, m), F0 (m, m): its information.
        design: pool rows of the design's poses (node ``first + i`` is ``design[i]``).
        Q, P, D: the nodes (N, n) [rad], their elbow angles (N,) [rad], the move graph (N, N) [s].
        first: index of the first design node (1, or 2 with an end node at 1).
        vias: pool rows of the via-poses (the last nodes).
        min_separation_rad: a swapped-in pose keeps this far from the design's others (max joint).
    """

    arm: SessionArm
    q_pool: np.ndarray
    blocks: np.ndarray
    F0: np.ndarray
    design: list[int]
    Q: np.ndarray
    P: np.ndarray
    D: np.ndarray
    first: int = 1
    vias: list[int] = field(default_factory=list)
    min_separation_rad: float = 0.0
    removed: set[int] = field(default_factory=set)
    swaps: list[tuple[int, str]] = field(default_factory=list)
    dropped: list[tuple[str, str]] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)
    checked: int = 0

    @property
    def n_required(self) -> int:
        return self.first + len(self.design)

    @functools.cached_property
    def free(self) -> SessionArm:
        """The measurer without the elbow band: the cheap first filter of candidates (the graph's rows
        are then checked with the band)."""
        return dataclasses.replace(self.arm, band_rad=0.0)

    def log_det(self, rows: Iterable[int]) -> float:
        B = self.blocks[list(rows)].reshape(-1, self.blocks.shape[2])
        return _logdet(self.F0 + B.T @ B)

    # ---------------------------------------------------------------- via-poses

    def add_via(self, A: np.ndarray, B: np.ndarray) -> bool:
        """A pool pose linking node sets A and B by feasible moves (the quickest link wins): the pool
        poses nearest the gap's midpoint, checked against the nodes of each side nearest it."""
        gap = np.abs(self.Q[A][:, None] - self.Q[B][None]).max(axis=2)
        x, y = np.unravel_index(np.argmin(gap), gap.shape)
        mid = 0.5 * (self.Q[A[x]] + self.Q[B[y]])
        skip = set(self.design) | set(self.vias)
        near = [int(r) for r in np.argsort(np.abs(self.q_pool - mid).max(axis=1)) if int(r) not in skip]
        near = near[:VIA_CANDIDATES]
        c_psi, _, c_why = pose_states(self.arm, self.q_pool[near])
        good = np.flatnonzero(c_why == "ok")
        if good.size == 0:
            return False
        side = [S[np.argsort(np.abs(self.Q[S] - mid).max(axis=1))[:_VIA_TARGETS]] for S in (A, B)]
        targets = np.concatenate(side)
        ci, nj = np.repeat(good, targets.size), np.tile(targets, good.size)
        v = check_transitions(self.free, self.q_pool[np.array(near)[ci]], self.Q[nj], c_psi[ci], self.P[nj])
        self.checked += ci.size
        T = v.duration_s.reshape(good.size, targets.size)
        na = side[0].size
        link = T[:, :na].min(axis=1) + T[:, na:].min(axis=1)
        for best in np.argsort(link)[: _VIA_TRIES]:  # the quickest links first, checked over the band
            if not np.isfinite(link[best]):
                return False
            row = near[good[best]]
            Q, P, D = with_node_added(self.arm, self.Q, self.P, self.D, self.q_pool[row], c_psi[good[best]])
            self.checked += Q.shape[0] - 1
            if np.isfinite(D[-1, side[0]]).any() and np.isfinite(D[-1, side[1]]).any():
                self.Q, self.P, self.D = Q, P, D
                self.vias.append(row)
                return True
        return False

    # ---------------------------------------------------------------- elbow angles

    def other_elbow(self, node: int, reach: np.ndarray) -> bool:
        """Another usable elbow angle at ``node`` (the best of up to :data:`ELBOW_ALTERNATIVES`, spread
        over the turn) that links it to a node of ``reach``."""
        table = elbow_table(self.arm, self.Q[node][None])
        cells = np.argsort(-table.margin_rad[0])
        cells = cells[np.isfinite(table.margin_rad[0][cells])]
        tried: list[float] = [float(self.P[node])]
        picks: list[int] = []
        for c in cells:
            psi = float(table.psi_rad[c])
            if min(abs(np.angle(np.exp(1j * (psi - t)))) for t in tried) >= _ELBOW_SPREAD_RAD:
                tried.append(psi)
                picks.append(int(c))
            if len(picks) == ELBOW_ALTERNATIVES:
                break
        reach = np.asarray(reach, int)
        reach = reach[reach != node]
        if not picks or reach.size == 0:
            return False
        p = states_at(self.arm, np.repeat(self.Q[node][None], len(picks), 0), _rows(table, len(picks)),
                      np.array(picks))[0]
        ai, rj = np.repeat(np.arange(len(picks)), reach.size), np.tile(reach, len(picks))
        links, _ = linked_any(
            self.free, np.repeat(self.Q[node][None], ai.size, 0), self.Q[rj], p[ai], self.P[rj], ai, len(picks)
        )
        self.checked += ai.size
        for a in np.flatnonzero(links)[:2]:  # then over the band
            Q, P, D = with_node_moved(self.arm, self.Q, self.P, self.D, node, self.Q[node], p[a])
            self.checked += Q.shape[0] - 1
            if np.isfinite(D[node, reach]).any():
                self.Q, self.P, self.D = Q, P, D
                return True
        return False

    # ---------------------------------------------------------------- both at once

    def via_or_elbow(self, A: np.ndarray, B: np.ndarray, via: bool, node: int | None, reach: np.ndarray) -> bool:
        """``(via and add_via(A, B)) or (node is not None and other_elbow(node, reach))``, the two tried at
        once where both may be (one each on its own copy of the chain, on two cores: :mod:`optcal.forked_calls`);
        the same chain and the same moves counted as one after the other."""
        if not via or node is None or not forked_calls.will_fork():
            return (via and self.add_via(A, B)) or (node is not None and self.other_elbow(node, reach))
        start = self.checked
        tries = [dataclasses.replace(self, vias=list(self.vias)) for _ in range(2)]

        def elbow() -> tuple[bool | None, tuple[np.ndarray, np.ndarray, np.ndarray, list[int], int]]:
            try:
                return tries[1].other_elbow(node, reach), tries[1]._outcome()
            except Exception:  # raised again below where one after the other raises it
                return None, tries[1]._outcome()

        (via_ok, v), (elbow_ok, e) = forked_calls.call_all([lambda: (tries[0].add_via(A, B), tries[0]._outcome()), elbow])
        if via_ok:
            self.Q, self.P, self.D, self.vias, self.checked = v
            return True
        if elbow_ok is None:  # the elbow's error, raised here as one after the other raises it
            self.checked = v[4]
            return self.other_elbow(node, reach)
        self.checked += v[4] - start + e[4] - start  # the via's checks, then the elbow's
        if elbow_ok:
            self.Q, self.P, self.D = e[:3]
        return bool(elbow_ok)

    def _outcome(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int], int]:
        return self.Q, self.P, self.D, self.vias, self.checked

    # ---------------------------------------------------------------- swaps and drops

    def _separated(self, rows: np.ndarray, skip: int) -> np.ndarray:
        """(len(rows),) pool rows at least ``min_separation_rad`` from every design pose but ``skip``."""
        others = [p for i, p in enumerate(self.design) if i != skip]
        if self.min_separation_rad <= 0 or not others:
            return np.ones(rows.size, bool)
        d = np.abs(self.q_pool[rows][:, None] - self.q_pool[others][None]).max(axis=2)
        return d.min(axis=1) >= self.min_separation_rad

    def swap(self, i: int, reason: str, reach: npt.ArrayLike | None = None) -> bool:
        """Replace design pose i by the best-ranked candidate with two feasible moves (one into
        ``reach`` when given), trying up to :data:`SWAP_CANDIDATES`; False when none chains."""
        node = self.first + i
        self.removed.add(self.design[i])
        kept = [int(r) for r in swap_ranking(self.blocks, self.F0, self.design, i) if int(r) not in self.removed]
        ranked = np.array(kept[:SWAP_CANDIDATES], int)
        ranked = ranked[self._separated(ranked, i)]
        others = np.delete(np.arange(self.Q.shape[0]), node)
        targets = others if reach is None else np.asarray(reach, int)
        targets = targets[targets != node]
        for start, stop in _batches(ranked.size):
            batch = ranked[start:stop]
            c_psi, _, c_why = pose_states(self.arm, self.q_pool[batch])
            good = np.flatnonzero(c_why == "ok")
            if good.size == 0:
                continue
            ci, tj = np.repeat(good, targets.size), np.tile(targets, good.size)
            g = np.repeat(np.arange(good.size), targets.size)
            links, _ = linked_any(self.free, self.q_pool[batch[ci]], self.Q[tj], c_psi[ci], self.P[tj], g, good.size)
            self.checked += ci.size
            for r in good[links][:_SWAP_TRIES]:  # best-ranked first: its moves over the band, then the rule
                Q, P, D = with_node_moved(self.arm, self.Q, self.P, self.D, node, self.q_pool[batch[r]], c_psi[r])
                self.checked += others.size
                linked = reach is None or np.isfinite(D[node, targets]).any()
                if linked and np.isfinite(D[node, others]).sum() >= min(2, others.size):
                    self.design[i] = int(batch[r])
                    self.Q, self.P, self.D = Q, P, D
                    self.swaps.append((node - self.first + 1, reason))
                    return True
            self.removed.update(int(r) for r in batch)
        return False

    def drop(self, i: int, reason: str) -> None:
        """Leave design pose i out of the session (its node removed)."""
        node = self.first + i
        self.dropped.append((self.labels[i] if self.labels else str(i + 1), reason))
        del self.design[i]
        if self.labels:
            del self.labels[i]
        keep = np.delete(np.arange(self.Q.shape[0]), node)
        self.Q, self.P, self.D = self.Q[keep], self.P[keep], self.D[np.ix_(keep, keep)]
