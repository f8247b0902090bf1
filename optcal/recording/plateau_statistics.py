"""What the kept plateaus say: their pooled repeatability, and their places in the plan (typed, with ``to_json()``).

The sections ``repeatability``, ``plan`` and each plateau's ``match`` of ``extract.json``; the
extract summary and report read these objects, not the document.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from optcal.files.json_document import JsonObject
from optcal.identification.noise_model import NoiseModel
from optcal.recording.plan_matching import PlanMatch
from optcal.recording.plateau_average import Plateau

__all__ = [
    "FarPlateau",
    "PlanCoverage",
    "PlateauMatch",
    "Repeatability",
    "plan_coverage",
    "plateau_matches",
    "repeatability",
]


@dataclass(frozen=True)
class Repeatability:
    """The kept plateaus' pooled per-axis sample std (the instrument's repeatability at rest), and
    what it makes of an averaged pose's noise (``/ sqrt(samples)``, for independent samples).

    Attributes:
        position_mm, orientation_deg: (3,) the pooled scatter per axis.
        median_samples: the median number of measurer samples per plateau.
        averaged_pose_mm, averaged_pose_deg: the mean scatter over ``sqrt(median_samples)``.
        noise_position_mm, noise_orientation_deg: the setup's noise model, to compare.
    """

    position_mm: tuple[float, ...]
    orientation_deg: tuple[float, ...]
    median_samples: float
    averaged_pose_mm: float
    averaged_pose_deg: float
    noise_position_mm: float
    noise_orientation_deg: float

    def to_json(self) -> JsonObject:
        return {
            "position_mm": list(self.position_mm),
            "orientation_deg": list(self.orientation_deg),
            "median_samples": self.median_samples,
            "averaged_pose_mm": self.averaged_pose_mm,
            "averaged_pose_deg": self.averaged_pose_deg,
            "noise_model": {
                "position_mm": self.noise_position_mm,
                "orientation_deg": self.noise_orientation_deg,
            },
        }


def repeatability(kept: Sequence[Plateau], noise: NoiseModel) -> Repeatability | None:
    """The :class:`Repeatability` of the kept plateaus (None without one)."""
    if not kept:
        return None
    n = np.array([p.n_measurer for p in kept], dtype=float)
    pos = np.array([p.position_std_m for p in kept])
    ori = np.array([p.orientation_std_rad for p in kept])
    w = (n - 1)[:, None]
    pos_std = np.sqrt(np.sum(w * pos**2, axis=0) / np.sum(w))
    ori_std = np.sqrt(np.sum(w * ori**2, axis=0) / np.sum(w))
    n_typical = float(np.median(n))
    return Repeatability(
        tuple(float(v) * 1e3 for v in pos_std),
        tuple(math.degrees(v) for v in ori_std),
        n_typical,
        float(np.mean(pos_std)) * 1e3 / math.sqrt(n_typical),
        math.degrees(float(np.mean(ori_std))) / math.sqrt(n_typical),
        noise.sigma_position_m * 1e3,
        math.degrees(noise.sigma_orientation_rad),
    )


@dataclass(frozen=True)
class PlateauMatch:
    """A kept plateau's place in the plan: ``status`` ``"matched"``, ``"far"`` or ``"repeat"``; ``pose``
    its plan label (None unless matched); the nearest planned pose and its distance [deg]."""

    status: str
    pose: str | None
    nearest_pose: str
    distance_deg: float

    def to_json(self) -> JsonObject:
        return {
            "status": self.status,
            "pose": self.pose,
            "nearest_pose": self.nearest_pose,
            "distance_deg": self.distance_deg,
        }


def plateau_matches(
    plateaus: Sequence[Plateau], match: PlanMatch | None, labels: Sequence[str]
) -> list[PlateauMatch | None]:
    """Each plateau's :class:`PlateauMatch` (None for a dropped one, or without a plan's match)."""
    out: list[PlateauMatch | None] = []
    k = 0
    for p in plateaus:
        found = None
        if p.kept and match is not None:
            r = int(match.row[k])
            found = PlateauMatch(
                match.status[k],
                labels[r] if r >= 0 else None,
                labels[match.nearest[k]],
                math.degrees(match.distance_rad[k]),
            )
        k += p.kept
        out.append(found)
    return out


@dataclass(frozen=True)
class FarPlateau:
    """A kept plateau far from every planned pose: its number (1-based, all plateaus), the nearest
    planned pose and its distance [deg]."""

    plateau: int
    nearest_pose: str
    distance_deg: float


@dataclass(frozen=True)
class PlanCoverage:
    """The plan's rows found, missing, repeated and far (``extract.json``'s ``plan``).

    Attributes:
        source: the plan file; found, missing: the planned labels measured and not.
        repeats: ``(plateau number, pose)`` of the plateaus repeating a measured pose (not written).
        far: the plateaus far from every planned pose.
    """

    source: str
    found: tuple[str, ...]
    missing: tuple[str, ...]
    repeats: tuple[tuple[int, str], ...]
    far: tuple[FarPlateau, ...]

    def to_json(self) -> JsonObject:
        return {
            "source": self.source,
            "found": list(self.found),
            "missing": list(self.missing),
            "repeats": [{"plateau": k, "pose": pose} for k, pose in self.repeats],
            "far": [
                {"plateau": f.plateau, "nearest_pose": f.nearest_pose, "distance_deg": f.distance_deg}
                for f in self.far
            ],
        }


def plan_coverage(
    source: str, labels: Sequence[str], plateaus: Sequence[Plateau], match: PlanMatch | None
) -> PlanCoverage:
    """The :class:`PlanCoverage` of the kept plateaus' ``match`` against the plan's ``labels``."""
    if match is None:
        return PlanCoverage(source, (), tuple(labels), (), ())
    kept_index = [i for i, p in enumerate(plateaus) if p.kept]
    return PlanCoverage(
        source,
        tuple(labels[r] for r in sorted(int(r) for r in match.row if r >= 0)),
        tuple(labels[r] for r in match.missing),
        tuple(
            (kept_index[k] + 1, labels[match.nearest[k]])
            for k, st in enumerate(match.status)
            if st == "repeat"
        ),
        tuple(
            FarPlateau(kept_index[k] + 1, labels[match.nearest[k]], math.degrees(match.distance_rad[k]))
            for k, st in enumerate(match.status)
            if st == "far"
        ),
    )
