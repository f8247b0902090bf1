"""Starting frames from the data when the setup gives no nominal base or tool.

Closed form of ``T_measured,i = X · T_robot(q_i) · Y`` (X = T_world_base,
Y = T_foot_tool; robot-world / hand-eye type) at zero offsets:
- rotations: for pose pairs, ``R_mi R_mj^T = R_X (R_i R_j^T) R_X^T``, so the
  rotation vectors of the two sides are related by ``R_X`` (Kabsch over all
  pairs); then ``R_Y`` is the projected mean of ``R_i^T R_X^T R_mi``;
- translations: ``p_mi - R_X p_i = p_X + R_X R_i p_Y``, linear least squares.
Position-only data: ``p_mi = p_X + R_X (p_i + R_i p_Y)`` alternated between a
Kabsch fit of ``(R_X, p_X)`` and a linear fit of ``(p_X, p_Y)``; the tool
orientation is unobservable and set to identity.
The calibration then starts from these frames and converges as from a good nominal.
"""

from __future__ import annotations

import numpy as np

from optcal.errors import IdentifiabilityError
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import log_so3, project_so3

__all__ = ["initial_frames"]


def _kabsch(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Rotation R minimising sum |R a_k - b_k|^2 (rows of A, B)."""
    return project_so3(B.T @ A)


def _translations(R_X: np.ndarray, T_r: np.ndarray, p_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least squares of ``p_m - R_X p_r = p_X + R_X R_r p_Y`` for (p_X, p_Y)."""
    N = p_m.shape[0]
    A = np.zeros((N, 3, 6))
    A[:, :, :3] = np.eye(3)
    A[:, :, 3:] = R_X @ T_r[:, :3, :3]
    b = p_m - T_r[:, :3, 3] @ R_X.T
    sol, *_ = np.linalg.lstsq(A.reshape(3 * N, 6), b.reshape(3 * N), rcond=None)
    return sol[:3], sol[3:]


def initial_frames(
    chain: Chain,
    q_rad: np.ndarray,
    T_world_tool: np.ndarray,
    has_orientation: bool,
    T_world_base: np.ndarray | None = None,
    T_foot_tool: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, str]:
    """``(T_world_base, T_foot_tool, how)`` from measurements; a given frame is kept as it is."""
    T_r = fk(chain, q_rad)
    p_m, R_m = T_world_tool[:, :3, 3], T_world_tool[:, :3, :3]
    N = q_rad.shape[0]
    if N < 3:
        raise IdentifiabilityError(
            "at least 3 poses are needed to initialise the base and tool from the data"
        )
    if T_world_base is not None and T_foot_tool is not None:
        return T_world_base, T_foot_tool, "the setup's nominal base and tool"
    if T_world_base is not None:  # only the tool is unknown: Y = (X T_r)^-1 T_m, averaged
        Y = np.linalg.inv(T_world_base @ T_r) @ T_world_tool
        T_y = np.eye(4)
        T_y[:3, :3] = project_so3(Y[:, :3, :3].mean(axis=0)) if has_orientation else np.eye(3)
        T_y[:3, 3] = _translations(T_world_base[:3, :3], T_r, p_m - T_world_base[:3, 3])[1]
        return T_world_base, T_y, "the setup's nominal base; the tool by least squares on the data"
    if has_orientation:
        i, j = np.triu_indices(N, 1)
        if i.size > 4000:  # enough pairs for a 3-parameter fit
            keep = np.random.default_rng(0).choice(i.size, 4000, replace=False)
            i, j = i[keep], j[keep]
        a = log_so3(R_m[i] @ np.swapaxes(R_m[j], 1, 2))
        b = log_so3(T_r[i, :3, :3] @ np.swapaxes(T_r[j, :3, :3], 1, 2))
        ok = (np.linalg.norm(b, axis=1) < np.deg2rad(170)) & (np.linalg.norm(b, axis=1) > 1e-3)
        if np.count_nonzero(ok) < 2:
            raise IdentifiabilityError(
                "the poses barely rotate the limb: the base cannot be initialised from the data"
            )
        R_X = _kabsch(b[ok], a[ok])
        if T_foot_tool is None:
            R_Y = project_so3(np.mean(np.swapaxes(T_r[:, :3, :3], 1, 2) @ R_X.T @ R_m, axis=0))
        else:
            R_Y = T_foot_tool[:3, :3]
        how = "closed form X·T_robot·Y from the measured rotations and positions"
    else:
        R_X = np.eye(3)
        p_Y = np.zeros(3) if T_foot_tool is None else T_foot_tool[:3, 3]
        for _ in range(100):
            f = T_r[:, :3, 3] + np.einsum("nij,j->ni", T_r[:, :3, :3], p_Y)
            fc, pc = f - f.mean(axis=0), p_m - p_m.mean(axis=0)
            R_X = _kabsch(fc, pc)
            _, p_Y_new = _translations(R_X, T_r, p_m)
            if T_foot_tool is not None:
                break
            if np.abs(p_Y_new - p_Y).max() < 1e-12:
                break
            p_Y = p_Y_new
        R_Y = np.eye(3) if T_foot_tool is None else T_foot_tool[:3, :3]
        how = "alternating fit of X·T_robot·p_tool on positions (tool orientation unobservable: identity)"
    X, Y = np.eye(4), np.eye(4)
    X[:3, :3], Y[:3, :3] = R_X, R_Y
    X[:3, 3], Y[:3, 3] = _translations(R_X, T_r, p_m)
    if T_foot_tool is not None:
        Y = T_foot_tool
        how += " (the setup's nominal tool)"
    return X, Y, how
