"""Residual norms per pose: position [mm] and orientation angle [deg], before or after a fit."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.units import m_to_mm, rad_to_deg
from optcal.identification.identification_problem import IdentificationProblem

__all__ = ["ResidualStats", "residual_stats"]


@dataclass(frozen=True)
class ResidualStats:
    """Per-pose residual norms: position [mm] and orientation angle [deg].

    Attributes:
        position_mm: (N,) ``|p_model - p_measured|``.
        orientation_deg: (N,) angle of ``R_measured^T R_model``, or None (position-only).
    """

    position_mm: np.ndarray
    orientation_deg: np.ndarray | None

    @staticmethod
    def _summary(v: np.ndarray) -> dict[str, float]:
        return {"mean": float(v.mean()), "rms": float(np.sqrt(np.mean(v**2))), "max": float(v.max())}

    def to_json(self) -> JsonObject:
        out: dict[str, JsonValue] = {"position_mm": self._summary(self.position_mm)}
        out["orientation_deg"] = None if self.orientation_deg is None else self._summary(self.orientation_deg)
        return out


def residual_stats(
    problem: IdentificationProblem, x: np.ndarray, errors: tuple[np.ndarray, np.ndarray] | None = None
) -> ResidualStats:
    """Residual norms of ``problem`` at parameters ``x``.

    With several markers a pose's position residual is the rms over its measured
    markers of ``|p_model - p_measured|``. ``errors``: ``problem.pose_errors(x)`` when the
    caller has them already.
    """
    e_pos, e_ori = problem.pose_errors(x) if errors is None else errors
    seen = problem.marker_seen.sum(axis=1)
    pos = m_to_mm(np.sqrt(np.sum(e_pos**2, axis=1) / seen))
    ori = rad_to_deg(np.linalg.norm(e_ori, axis=1)) if problem.use_orientation else None
    return ResidualStats(pos, ori)
