"""The measured tool pose of the measurer's samples: recorded as poses, or its joints' forward kinematics.

A pose stream's sample is ``[x, y, z, R row-major]`` (12,) [m, 1]. A joint-state
measurer's sample stays its joints (7,) [rad]: they are what it measured, and
the tool pose ``T_base_flange(a) · T_flange_tcp`` is computed only where it is
needed (the coarse offset's grid, the refinement's samples, each plateau's
mean), not for every sample of an hour at 1 kHz. Its stillness is tested on
the joints: each within ``still_position_mm`` over the measurer's reach (the
sum of its link lengths: a joint moving that much moves the tool at most that
far, one joint at a time). A plateau's mean pose is the pose of the mean
joints (equal to the mean of the poses to second order in the joint noise,
1e-10 m at 2e-5 rad), its scatter the joint scatter through the pose's
Jacobian there (first order).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from optcal.errors import ArgumentError
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import log_so3, matmul3
from optcal.recording.recording_settings import RecordingSettings
from optcal.recording.rotation_mean import rotation_mean

__all__ = ["FK_CHUNK", "MeasuredPose"]

FK_CHUNK = 20_000  # samples per forward-kinematics call
_STEP_RAD = 1e-6  # central-difference step of the pose's Jacobian in the joints


def _std(v: np.ndarray) -> np.ndarray:
    return v.std(axis=0, ddof=1) if v.shape[0] > 1 else np.zeros(v.shape[1])


@dataclass(frozen=True, eq=False)
class MeasuredPose:
    """How the measurer's samples become tool poses.

    Attributes:
        chain: the measurer's chain when the samples are its joints, None when they are poses.
        T_flange_tcp: (4, 4) the tool frame the measurer reports, in its flange frame.
    """

    chain: Chain | None = None
    T_flange_tcp: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def from_joints(self) -> bool:
        return self.chain is not None

    @property
    def joints(self) -> Chain:
        """The measurer's chain, whose joints the samples are; :class:`~optcal.errors.ArgumentError`
        when the samples are poses."""
        if self.chain is None:
            raise ArgumentError("pose", "its samples are poses, not a measurer's joints")
        return self.chain

    @property
    def reach_m(self) -> float:
        """The measurer's reach [m]: its link lengths and the tool frame's offset, summed."""
        c = self.joints
        reach = np.linalg.norm(c.placements[:, :3, 3], axis=1).sum() + np.linalg.norm(c.T_last_tip[:3, 3])
        return float(reach + np.linalg.norm(self.T_flange_tcp[:3, 3]))

    def poses(self, values: np.ndarray) -> np.ndarray:
        """``T_world_tool`` (N, 4, 4) of samples (N, 7 or 12)."""
        values = np.asarray(values, dtype=float)
        if self.from_joints:
            return (
                np.concatenate(
                    [
                        fk(self.joints, values[a : a + FK_CHUNK]) @ self.T_flange_tcp
                        for a in range(0, len(values), FK_CHUNK)
                    ]
                )
                if len(values)
                else np.zeros((0, 4, 4))
            )
        T = np.zeros((values.shape[0], 4, 4))
        T[:, :3, 3] = values[:, :3]
        T[:, :3, :3] = values[:, 3:].reshape(-1, 3, 3)
        T[:, 3, 3] = 1.0
        return T

    def positions(self, values: np.ndarray) -> np.ndarray:
        """Tool positions (N, 3) [m] of samples (N, 7 or 12)."""
        if not self.from_joints:
            return np.asarray(values)[:, :3]
        return np.concatenate([self.poses(values[a : a + FK_CHUNK])[:, :3, 3] for a in range(0, len(values), FK_CHUNK)])

    def still_thresholds(self, settings: RecordingSettings) -> np.ndarray:
        """The peak-to-peak of each sample column that is still (module docstring)."""
        if self.from_joints:
            return np.full(self.joints.n_joints, settings.still_position_m / self.reach_m)
        return np.r_[np.full(3, settings.still_position_m), np.full(9, settings.still_orientation_rad)]

    def average(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(T_world_tool (4, 4), position_std_m (3,), orientation_std_rad (3,))`` of samples (n >= 1, k):
        the mean pose and the per-axis sample std (orientation: of ``Log(R_meanᵀ R)``, mean frame's axes)."""
        values = np.asarray(values, dtype=float)
        if not self.from_joints:
            T = np.eye(4)
            T[:3, 3] = values[:, :3].mean(axis=0)
            T[:3, :3], dev = rotation_mean(values[:, 3:].reshape(-1, 3, 3))
            return T, _std(values[:, :3]), _std(dev)
        q = values.mean(axis=0)
        n = q.size
        steps = np.vstack([q, q + _STEP_RAD * np.eye(n), q - _STEP_RAD * np.eye(n)])
        T = self.poses(steps)
        J_p = (T[1 : n + 1, :3, 3] - T[n + 1 :, :3, 3]).T / (2 * _STEP_RAD)  # (3, n) [m/rad]
        R0t = T[0, :3, :3].T
        J_o = (log_so3(matmul3(R0t, T[1 : n + 1, :3, :3])) - log_so3(matmul3(R0t, T[n + 1 :, :3, :3]))).T / (2 * _STEP_RAD)
        cov = np.atleast_2d(np.cov(values, rowvar=False)) if values.shape[0] > 1 else np.zeros((n, n))
        p_std = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", J_p, cov, J_p), 0, None))
        o_std = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", J_o, cov, J_o), 0, None))
        return T[0], p_std, o_std
