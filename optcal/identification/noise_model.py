"""The measurement noise model: one sigma per position axis and per rotation component.

Its convention is the residuals' (:mod:`optcal.identification.identification_problem`):
positions along the world axes, rotations on the right of the measured orientation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optcal.kinematics.rigid_motion import exp_so3

__all__ = ["NoiseModel"]


@dataclass(frozen=True)
class NoiseModel:
    """Measurement noise, 1 sigma per axis.

    Attributes:
        sigma_position_m: [m] per position axis.
        sigma_orientation_rad: [rad] per rotation-vector component.
    """

    sigma_position_m: float
    sigma_orientation_rad: float

    def perturb(self, T_world_tool: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Poses ``T_world_tool`` (..., 4, 4) moved by noise ``y`` (..., 6) or (..., 3) in sigma units.

        Positions along the world axes (``+ sigma_position_m y[:3]``), rotations on the
        right (``R Exp(sigma_orientation_rad y[3:])``): the convention of the residuals.
        """
        T = np.array(T_world_tool, dtype=float, copy=True)
        y = np.asarray(y, dtype=float)
        T[..., :3, 3] += self.sigma_position_m * y[..., :3]
        if y.shape[-1] == 6:
            T[..., :3, :3] = T[..., :3, :3] @ exp_so3(self.sigma_orientation_rad * y[..., 3:])
        return T
