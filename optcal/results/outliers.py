"""Outlier poses: studentised pose residuals and robust-loss weights.

For pose i with weighted residual block ``r_i`` (3 or 6 rows) and hat-matrix
block ``H_ii = J_i (J^T W J)^-1 J_i^T``, the studentised statistic
``t_i = r_i^T (I - H_ii)^-1 r_i`` is chi-square with 3 or 6 degrees of
freedom under the noise model. A pose is flagged when its p-value is below
``alpha / N`` (Bonferroni over the poses; ``alpha = 0.01``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optcal.errors import ArgumentError
from optcal.files.json_document import JsonObject

__all__ = [
    "LOSSES",
    "ROBUST_SCALE",
    "FlaggedPose",
    "OutlierReport",
    "loss_weights",
    "outlier_report",
    "studentised_outliers",
    "studentised_statistic",
]

LOSSES = ("linear", "huber", "soft_l1", "cauchy")
ROBUST_SCALE = 2.0  # robust loss scale in units of the noise model's sigma
ALPHA = 0.01


@dataclass(frozen=True)
class FlaggedPose:
    """A pose the outlier test flagged.

    Attributes:
        pose: its label; index: its row among the fitted poses.
        position_mm, orientation_deg: its residuals after the fit (orientation None: position-only).
        statistic: studentised pose residual (chi-square under the noise model); p_value: its p-value.
    """

    pose: str
    index: int
    position_mm: float
    orientation_deg: float | None
    statistic: float
    p_value: float

    def to_json(self) -> JsonObject:
        return {
            "pose": self.pose,
            "index": self.index,
            "position_mm": self.position_mm,
            "orientation_deg": self.orientation_deg,
            "statistic": self.statistic,
            "p_value": self.p_value,
        }


def loss_weights(residual: np.ndarray, loss: str, f_scale: float = ROBUST_SCALE) -> np.ndarray:
    """IRLS row weights ``sqrt(rho'(z))``, ``z = (r / f_scale)^2``, of scipy's robust losses."""
    z = (np.asarray(residual) / f_scale) ** 2
    if loss == "linear":
        d = np.ones_like(z)
    elif loss == "huber":
        d = np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1.0)))
    elif loss == "soft_l1":
        d = 1.0 / np.sqrt(1.0 + z)
    elif loss == "cauchy":
        d = 1.0 / (1.0 + z)
    else:
        raise ArgumentError("loss", f"must be one of {', '.join(LOSSES)}, got '{loss}'")
    return np.sqrt(d)


@dataclass(frozen=True)
class OutlierReport:
    """Studentised pose residuals.

    Attributes:
        statistic: (N,) ``t_i`` (chi-square, ``dof`` degrees of freedom under the model).
        p_value: (N,) upper-tail probability of ``t_i``.
        flagged: (N,) bool, ``p_value < alpha / N``.
        dof: 3 (position only) or 6.
        alpha: family-wise level.
    """

    statistic: np.ndarray
    p_value: np.ndarray
    flagged: np.ndarray
    dof: int
    alpha: float = ALPHA


def studentised_outliers(
    J_data: np.ndarray, r_data: np.ndarray, F_inv: np.ndarray, rows_per_pose: int
) -> OutlierReport:
    """Studentised statistics of each pose.

    Args:
        J_data: (N * rpp, m) weighted data Jacobian of the estimated parameters.
        r_data: (N * rpp,) weighted data residuals.
        F_inv: (m, m) inverse information (with priors, robust weights) of the estimate.
    """
    return outlier_report(studentised_statistic(J_data, r_data, F_inv, rows_per_pose), rows_per_pose)


def studentised_statistic(
    J_data: np.ndarray, r_data: np.ndarray, F_inv: np.ndarray, rows_per_pose: int
) -> np.ndarray:
    """(N,) ``t_i`` of the poses of one block of rows (arguments as :func:`studentised_outliers`);
    a pose's statistic needs only its own rows and ``F_inv``, so large data go chunk by chunk."""
    N = r_data.size // rows_per_pose
    Jb = J_data.reshape(N, rows_per_pose, -1)
    rb = r_data.reshape(N, rows_per_pose)
    H = Jb @ F_inv @ np.swapaxes(Jb, 1, 2)
    M = np.eye(rows_per_pose) - H
    # leverage 1 (a pose the estimate fits exactly) carries no residual information
    M = M + 1e-12 * np.eye(rows_per_pose)
    return np.einsum("ni,ni->n", rb, np.linalg.solve(M, rb[..., None])[..., 0])


def outlier_report(statistic: np.ndarray, rows_per_pose: int) -> OutlierReport:
    """p-values and Bonferroni flags of the (N,) studentised statistics of all poses."""
    # lazily: scipy.special costs 0.3 s to import, and the planner and score never need it
    from scipy.special import gammaincc

    t = np.asarray(statistic, dtype=float)
    p = gammaincc(rows_per_pose / 2.0, t / 2.0)  # chi-square upper tail
    return OutlierReport(t, p, p < ALPHA / t.size, rows_per_pose)
