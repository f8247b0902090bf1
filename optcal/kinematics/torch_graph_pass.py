"""Forward kinematics and the tip Jacobian as out-of-place torch products, so autograd runs through them.

The path of :class:`~optcal.kinematics.torch_kinematics.TorchChain` when its tensors need a
graph (gradients with respect to the placements or axes); the fast in-place path is
:mod:`optcal.kinematics.torch_kinematics`'s. Same maps: ``T_base_tip`` and the LOCAL tip
Jacobian, twist ``[v; w]`` in the tip's axes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from optcal.kinematics.torch_import import require_torch

if TYPE_CHECKING:
    import torch
else:
    torch = require_torch()  # TorchUnavailableError with the install hint when absent

__all__ = ["graph_pass"]


def graph_pass(
    placements: torch.Tensor, axes: torch.Tensor, T_last_tip: torch.Tensor, t: torch.Tensor, jacobian: bool
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``(T_base_tip (N, 4, 4), J_local (N, 6, n) or None)`` at joint values ``t`` (N, n), with
    out-of-place products of the tensors ``placements`` (n, 4, 4), unit ``axes`` (n, 3) and
    ``T_last_tip`` (4, 4) (a :class:`~optcal.kinematics.torch_kinematics.TorchChain`'s), so
    autograd runs through them."""
    N = t.shape[0]
    tt = t.T
    cos, sin = torch.cos(tt), torch.sin(tt)
    eye = torch.eye(3, dtype=t.dtype, device=t.device)
    R = eye[:, :, None].expand(3, 3, N)
    p = torch.zeros((3, 1), dtype=t.dtype, device=t.device)
    origins, w_axes = [], []
    for k in range(len(axes)):
        M = placements[k]
        p = p + _rotate(R, M[:3, 3])
        R = _times(R, M[:3, :3])
        origins.append(p)
        axis = axes[k]
        w_axes.append(_rotate(R, axis))
        K = _skew(axis)
        KK = K @ K
        R = R + _times(R, K) * sin[k] + _times(R, KK) * (1.0 - cos[k])
    L = T_last_tip
    p = (p + _rotate(R, L[:3, 3])).expand(3, N)
    R = _times(R, L[:3, :3])
    bottom = (
        torch.zeros((1, 4, N), dtype=t.dtype, device=t.device)
        + torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=t.dtype, device=t.device)[None, :, None]
    )
    T = torch.cat([torch.cat([R, p[:, None, :]], dim=1), bottom], dim=0).permute(2, 0, 1)
    if not jacobian:
        return T, None
    W = torch.stack([w.expand(3, N) for w in w_axes], dim=1)  # (3, n, N), base axes
    D = p[:, None, :] - torch.stack([o.expand(3, N) for o in origins], dim=1)
    V = torch.linalg.cross(W, D, dim=0)
    Rt = R[:, :, None, :]
    v_loc = Rt[0] * V[0] + Rt[1] * V[1] + Rt[2] * V[2]
    w_loc = Rt[0] * W[0] + Rt[1] * W[1] + Rt[2] * W[2]
    return T, torch.cat([v_loc, w_loc], dim=0).permute(2, 0, 1)


def _rotate(R: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``R v`` (3, N) for rotations R (3, 3, N) and a vector v (3,)."""
    return R[:, 0] * v[0] + R[:, 1] * v[1] + R[:, 2] * v[2]


def _times(R: torch.Tensor, M: torch.Tensor) -> torch.Tensor:
    """``R M`` (3, 3, N) for R (3, 3, N) and a matrix M (3, 3)."""
    return torch.einsum("acn,cb->abn", R, M)


def _skew(a: torch.Tensor) -> torch.Tensor:
    z = torch.zeros((), dtype=a.dtype, device=a.device)
    return torch.stack(
        [torch.stack([z, -a[2], a[1]]), torch.stack([a[2], z, -a[0]]), torch.stack([-a[1], a[0], z])]
    )
