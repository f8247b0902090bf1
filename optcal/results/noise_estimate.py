"""Noise from the data: a robust scale of the residuals, for the stds and the outlier test.

With a noise model far from the truth (a guess ten times too small), the
stds are wrong by the same factor and the outlier test flags most poses. The
residuals themselves say the noise: per kind (position [m], orientation
[rad]), over every measured residual component ``e``,

    sigma = 1.4826 · median(|e - median(e)|) · sqrt(m / (m - p))

(the median absolute deviation, scaled to a Gaussian's sigma, and corrected
for the ``p`` estimated parameters fitted from the ``m`` data rows). Being a
median, a few gross outliers barely move it, so the outlier test still finds
them. The fit is redone with this noise model (two rounds: the weights between
position and orientation change the estimate slightly).
"""

from __future__ import annotations

import numpy as np

from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.noise_model import NoiseModel

__all__ = ["MAD_TO_SIGMA", "METHOD", "robust_noise"]

MAD_TO_SIGMA = 1.4826  # 1 / Phi^-1(3/4): the MAD of a Gaussian times this is its sigma
METHOD = "1.4826 × median absolute deviation of the residual components, × sqrt(m / (m − p))"


def _mad_sigma(e: np.ndarray) -> float:
    return float(MAD_TO_SIGMA * np.median(np.abs(e - np.median(e))))


def robust_noise(problem: IdentificationProblem, x: np.ndarray, n_estimated: int) -> NoiseModel:
    """The :class:`NoiseModel` the residuals of ``problem`` at ``x`` show (see the module docstring).

    Where a kind has no rows (position-only data: orientation) the model's value is kept;
    a scale of zero (an exact fit) is floored at 1e-12 of the model's.
    """
    e_pos, e_ori = problem.pose_errors(x)
    seen = np.repeat(problem.marker_seen, 3, axis=1)
    pos = e_pos[seen]
    m = problem.n_observed_rows
    correction = np.sqrt(m / max(m - n_estimated, 1))
    noise = problem.noise
    sigma_p = max(_mad_sigma(pos) * correction, 1e-12 * noise.sigma_position_m)
    sigma_o = noise.sigma_orientation_rad
    if problem.use_orientation:
        sigma_o = max(_mad_sigma(e_ori.ravel()) * correction, 1e-12 * noise.sigma_orientation_rad)
    return NoiseModel(sigma_position_m=sigma_p, sigma_orientation_rad=sigma_o)
