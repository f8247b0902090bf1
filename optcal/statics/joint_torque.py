"""Joint torques of a wrench applied to the limb's tool: ``tau = J_limb(t)^T w``.

The wrench ``w = [f; m]`` is what the measurer applies to the limb's tool: a
force ``f`` [N] acting at the tool frame's origin and a moment ``m`` [N·m],
both expressed in the measurer's base frame F_W (``frame = "world"``, the
default) or in the tool frame's own axes (``frame = "tool"``).

By virtual work, joint k feels ``tau_k = f · v_k + m · w_k``, where ``[v_k; w_k]``
is the tool frame's twist per unit of joint k (the tool origin's velocity and
the angular velocity, in the same axes as the wrench). For a revolute joint with
axis ``a_k`` through ``o_k`` this is ``tau_k = a_k · (m + (p_tool - o_k) × f)``
[N·m], positive about the joint's axis; for a prismatic joint ``tau_k = a_k · f``
[N]. The torque is evaluated at the undeflected model angles ``t = q + dq``
(the deflection ``C·tau`` changes it only to second order).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk_jacobian
from optcal.kinematics.rigid_motion import adjoint_inverse

__all__ = ["WRENCH_FRAMES", "joint_torques", "tool_wrench"]

WRENCH_FRAMES = ("world", "tool")


def tool_wrench(wrench: npt.ArrayLike, R_world_tool: np.ndarray, frame: str = "world") -> np.ndarray:
    """The wrench (N, 6) ``[f; m]`` in the tool frame's axes, from ``frame`` axes.

    ``R_world_tool`` (N, 3, 3) is the tool's orientation (used only when ``frame = "world"``).
    """
    w = np.asarray(wrench, dtype=float)
    if frame not in WRENCH_FRAMES:
        raise ArgumentError("wrench_frame", f"must be one of {', '.join(WRENCH_FRAMES)}, got {frame!r}")
    if frame == "tool":
        return w
    R_t = np.swapaxes(np.asarray(R_world_tool, dtype=float), 1, 2)
    return np.concatenate([R_t @ w[:, :3, None], R_t @ w[:, 3:, None]], axis=1)[:, :, 0]


def joint_torques(
    chain: Chain,
    t_rad: np.ndarray,
    T_world_base: npt.ArrayLike,
    T_foot_tool: npt.ArrayLike,
    wrench: np.ndarray,
    frame: str = "world",
    backend: str = "numpy",
) -> np.ndarray:
    """Joint torques (N, n_joints) [N·m; N for a prismatic joint] of ``wrench`` (N, 6).

    ``t_rad`` (N, n_joints) are the model joint angles, ``T_world_base`` and
    ``T_foot_tool`` (4, 4) the frames; ``wrench`` rows are ``[fx, fy, fz, mx, my, mz]``
    [N, N·m] at the tool origin in ``frame`` axes (see the module docstring).
    """
    T_bf, J_tip = fk_jacobian(chain, t_rad, backend)
    xi_tool = adjoint_inverse(np.asarray(T_foot_tool, dtype=float)) @ J_tip  # (N, 6, n): tool twists
    R_world_tool = (np.asarray(T_world_base, dtype=float) @ T_bf @ T_foot_tool)[:, :3, :3]
    w_tool = tool_wrench(wrench, R_world_tool, frame)
    return np.einsum("nik,ni->nk", xi_tool, w_tool)
