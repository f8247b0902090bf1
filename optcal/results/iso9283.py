"""ISO 9283 pose and distance characteristics from repeated cycles: AP, RP, AD, RD.

For each pose P measured in n cycles (attained positions ``p_j``, rotations
``R_j``) against its commanded pose ``(p_c, R_c)`` (here: a model's prediction
at the commanded joints):

- pose accuracy ``AP_P = |p̄ - p_c|`` with ``AP_x, AP_y, AP_z = p̄ - p_c``, and
  ``AP_a, AP_b, AP_c`` the mean of the attained orientation deviations;
- pose repeatability ``RP_l = l̄ + 3 S_l``, ``l_j = |p_j - p̄|``,
  ``S_l = sqrt(Σ (l_j - l̄)² / (n - 1))``, and ``RP_a, RP_b, RP_c = ±3 S``;
- between two poses A and B measured in the same cycles: distance accuracy
  ``AD = D̄ - D_c`` (``D_j = |p_Aj - p_Bj|``, ``D_c = |p_cA - p_cB|``) and
  repeatability ``RD = ±3 S_D``.

Orientation deviations are the rotation vector ``Log(R_j R_cᵀ)`` in the
measuring frame's axes (x, y, z for a, b, c): for the small deviations a robot
makes it equals the standard's angle differences, and it has no gimbal lock
(a KUKA B near ±90° would make angle-by-angle differences meaningless).
Positions in mm and angles in deg at the edges; SI inside.

Cycles come from a ``cycle`` column or from repeated pose labels
(:func:`cycle_groups`); the commanded joints of a pose are the mean of its
joint readings over the cycles (equal to the command when the readings are the
commands).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.errors import DataError
from optcal.files.json_document import JsonObject
from optcal.files.units import m_to_mm, rad_to_deg
from optcal.kinematics.rigid_motion import log_so3

if TYPE_CHECKING:
    from optcal.files.pose_set import PoseSet

__all__ = ["CYCLE_COLUMN", "CycleGroups", "DistanceFigures", "Iso9283", "PoseFigures", "cycle_groups", "iso9283"]

CYCLE_COLUMN = "cycle"
MAX_PAIRS_POSES = 10  # up to this many poses every pair gets AD/RD; beyond, consecutive pairs only


@dataclass(frozen=True)
class CycleGroups:
    """Which row is which pose in which cycle.

    Attributes:
        labels: (P,) the poses' labels, sorted (digits as numbers: P1, P2, …, P10).
        pose_index: (N,) each row's pose (index into ``labels``), -1 for a pose measured once.
        cycle_index: (N,) each row's cycle (0, 1, …).
    """

    labels: tuple[str, ...]
    pose_index: np.ndarray
    cycle_index: np.ndarray


def _natural(label: str) -> tuple[int | str, ...]:
    """Sort key of a label: its digits as numbers (P2 before P10)."""
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", label))


def cycle_groups(poses: PoseSet) -> CycleGroups | None:
    """The repeated poses of a pose set (None: no pose is measured twice).

    With a ``cycle`` column, a pose is its label when labels repeat, else its
    place within the cycle (every cycle then has the same length); without, a
    pose is its label and the cycle its occurrence.
    """
    n = poses.n_poses
    labels = [str(v) for v in (poses.labels or tuple(str(i + 1) for i in range(n)))]
    cycles = poses.extra.get(CYCLE_COLUMN)
    repeated = len(set(labels)) < n
    if cycles is not None:
        cyc = [str(v).strip() for v in cycles]
        names = list(dict.fromkeys(cyc))
        cycle_index = np.array([names.index(c) for c in cyc], dtype=int)
        if not repeated:
            place = np.zeros(n, dtype=int)
            for c in range(len(names)):
                rows = np.flatnonzero(cycle_index == c)
                place[rows] = np.arange(rows.size)
            sizes = np.bincount(cycle_index)
            if np.unique(sizes).size > 1:
                raise DataError(
                    f"{poses.source}: the cycles have {sizes.min()} to {sizes.max()} rows; with unique pose labels "
                    "every cycle must measure the same poses in order (or repeat the pose labels)"
                )
            labels = [f"P{k + 1}" for k in place]
    elif repeated:
        seen: dict[str, int] = {}
        cycle_index = np.empty(n, dtype=int)
        for i, label in enumerate(labels):
            cycle_index[i] = seen.get(label, 0)
            seen[label] = cycle_index[i] + 1
    else:
        return None
    order = sorted(dict.fromkeys(labels), key=_natural)  # P1, P2, …, P10 (not the cycle's order)
    counts = {k: labels.count(k) for k in order}
    kept = [k for k in order if counts[k] >= 2]
    if not kept:
        return None
    pose_index = np.array([kept.index(k) if k in kept else -1 for k in labels], dtype=int)
    for p in range(len(kept)):
        c = cycle_index[pose_index == p]
        if np.unique(c).size != c.size:
            raise DataError(
                f"{poses.source}: pose {kept[p]} is measured twice in one cycle; give each cycle's rows a "
                "cycle number of their own"
            )
    return CycleGroups(tuple(kept), pose_index, cycle_index)


@dataclass(frozen=True)
class PoseFigures:
    """ISO 9283 pose characteristics of one pose (mm, deg).

    Attributes:
        label: the pose; n_cycles: attained measurements of it.
        AP_mm: pose accuracy; AP_xyz_mm: (3,) ``p̄ - p_c`` in the measuring frame's axes.
        AP_abc_deg: (3,) mean orientation deviation about x, y, z, or None (position-only).
        RP_mm: position repeatability ``l̄ + 3 S_l``; l_mean_mm, S_l_mm: its parts.
        RP_abc_deg: (3,) ``3 S`` of the orientation deviations (read ±), or None.
    """

    label: str
    n_cycles: int
    AP_mm: float
    AP_xyz_mm: np.ndarray
    AP_abc_deg: np.ndarray | None
    RP_mm: float
    l_mean_mm: float
    S_l_mm: float
    RP_abc_deg: np.ndarray | None

    def to_json(self) -> JsonObject:
        ap, rp = self.AP_abc_deg, self.RP_abc_deg
        return {
            "pose": self.label,
            "n_cycles": self.n_cycles,
            "AP_mm": self.AP_mm,
            "AP_x_mm": float(self.AP_xyz_mm[0]),
            "AP_y_mm": float(self.AP_xyz_mm[1]),
            "AP_z_mm": float(self.AP_xyz_mm[2]),
            **{f"AP_{k}_deg": float(ap[i]) if ap is not None else None for i, k in enumerate("abc")},
            "RP_mm": self.RP_mm,
            "l_mean_mm": self.l_mean_mm,
            "S_l_mm": self.S_l_mm,
            **{f"RP_{k}_deg": float(rp[i]) if rp is not None else None for i, k in enumerate("abc")},
        }


@dataclass(frozen=True)
class DistanceFigures:
    """ISO 9283 distance characteristics between two poses (mm).

    Attributes:
        pose_a, pose_b: the poses; n_cycles: cycles that measured both.
        D_commanded_mm: ``D_c``; D_mean_mm: ``D̄``; AD_mm: ``D̄ - D_c``; RD_mm: ``3 S_D`` (read ±).
    """

    pose_a: str
    pose_b: str
    n_cycles: int
    D_commanded_mm: float
    D_mean_mm: float
    AD_mm: float
    RD_mm: float

    def to_json(self) -> JsonObject:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class Iso9283:
    """The ISO 9283 figures of one model's commanded poses against the attained ones."""

    poses: tuple[PoseFigures, ...]
    distances: tuple[DistanceFigures, ...]

    def to_json(self) -> JsonObject:
        return {
            "poses": [p.to_json() for p in self.poses],
            "distances": [d.to_json() for d in self.distances],
            "max_AP_mm": max(p.AP_mm for p in self.poses),
            "max_RP_mm": max(p.RP_mm for p in self.poses),
        }


def _std(v: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.std(v, axis=axis, ddof=1)


def _pose(label: str, p: np.ndarray, R: np.ndarray | None, p_c: np.ndarray, R_c: np.ndarray | None) -> PoseFigures:
    bary = p.mean(axis=0)
    l_m = np.linalg.norm(p - bary, axis=1)  # the standard's l_j
    ap_abc = rp_abc = None
    if R is not None and R_c is not None:
        dev = log_so3(R @ R_c.T)
        ap_abc, rp_abc = rad_to_deg(dev.mean(axis=0)), rad_to_deg(3.0 * _std(dev))
    return PoseFigures(
        label,
        int(p.shape[0]),
        float(m_to_mm(np.linalg.norm(bary - p_c))),
        m_to_mm(bary - p_c),
        ap_abc,
        float(m_to_mm(l_m.mean() + 3.0 * _std(l_m))),
        float(m_to_mm(l_m.mean())),
        float(m_to_mm(_std(l_m))),
        rp_abc,
    )


def iso9283(
    T_attained: npt.ArrayLike, T_commanded: npt.ArrayLike, groups: CycleGroups, orientation: bool = True
) -> Iso9283:
    """ISO 9283 figures (see the module docstring).

    Args:
        T_attained: (N, 4, 4) measured poses, rows as ``groups``.
        T_commanded: (P, 4, 4) each pose's commanded pose (``groups.labels`` order).
        groups: which row is which pose in which cycle (:func:`cycle_groups`).
        orientation: whether the attained orientations are measured (else AP_a … and RP_a … are None).
    """
    T = np.asarray(T_attained, dtype=float)
    T_c = np.asarray(T_commanded, dtype=float)
    figures = []
    for k, label in enumerate(groups.labels):
        rows = np.flatnonzero(groups.pose_index == k)
        R = T[rows, :3, :3] if orientation else None
        figures.append(_pose(label, T[rows, :3, 3], R, T_c[k, :3, 3], T_c[k, :3, :3]))
    P = len(groups.labels)
    if P <= MAX_PAIRS_POSES:
        pairs = [(a, b) for a in range(P) for b in range(a + 1, P)]
    else:
        pairs = [(a, a + 1) for a in range(P - 1)]
    row_of = [
        {int(groups.cycle_index[i]): int(i) for i in np.flatnonzero(groups.pose_index == k)} for k in range(P)
    ]  # per pose: cycle -> row
    distances = []
    for a, b in pairs:
        ca, cb = row_of[a], row_of[b]
        both = sorted(set(ca) & set(cb))
        if len(both) < 2:
            continue
        D = np.linalg.norm(T[[ca[c] for c in both], :3, 3] - T[[cb[c] for c in both], :3, 3], axis=1)
        D_c = float(np.linalg.norm(T_c[a, :3, 3] - T_c[b, :3, 3]))
        distances.append(
            DistanceFigures(
                groups.labels[a],
                groups.labels[b],
                len(both),
                float(m_to_mm(D_c)),
                float(m_to_mm(D.mean())),
                float(m_to_mm(D.mean() - D_c)),
                float(m_to_mm(3.0 * _std(D))),
            )
        )
    return Iso9283(tuple(figures), tuple(distances))
