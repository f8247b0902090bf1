"""Batched forward kinematics and tip-frame Jacobians of a :class:`~optcal.kinematics.chain.Chain` in torch.

The same maps as :mod:`optcal.kinematics.forward_kinematics` (``T_base_tip`` (N, 4, 4)
and the LOCAL tip Jacobian ``J`` (N, 6, n_joints), twist ``[v; w]`` of the
tip in its own axes per rad), evaluated by :class:`TorchChain` in float64 by
default, on any torch device. :func:`fk_torch` and :func:`fk_jacobian_torch`
take and return numpy, with one cached :class:`TorchChain` per chain (what
``backend="torch"`` dispatches to). The comparison with pytorch_kinematics
lives beside the tests and benchmarks that use it (``tests/pk_compare.py``).

torch is optional: importing this module without it raises
:class:`~optcal.kinematics.torch_import.TorchUnavailableError` with the install
hint (:mod:`optcal.kinematics.torch_import`). ``import optcal`` and calibrating never import it.

Threads are torch's (never set here). On a CPU shared with other busy
processes its OpenMP workers can cost milliseconds per operation (measured on
2 cores: 3e4 instead of 3e6 Jacobians/s at times); an application that runs
beside other work may prefer ``OMP_NUM_THREADS=1`` (about 2.5e6 leg
Jacobians/s on one core, steadily).
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.kinematics.chain import Chain
from optcal.kinematics.torch_graph_pass import graph_pass
from optcal.kinematics.torch_import import require_torch

__all__ = ["TorchChain", "fk_jacobian_torch", "fk_torch"]

if TYPE_CHECKING:
    import torch
else:
    torch = require_torch()  # TorchUnavailableError with the install hint when absent

_CHUNK = 16384  # poses per CPU pass: keeps the (4, 4, chunk) and (n, 6, chunk) buffers in cache


@dataclass(frozen=True, eq=False)
class _JointPlan:
    """One joint's numbers for the fast path (read as Python floats; exact zeros are skipped)."""

    placement: np.ndarray  # (4, 4)
    axis: np.ndarray  # (3,)
    principal: int  # index of the axis if it is +-x, +-y or +-z, else -1
    sign: float  # the sign of that axis


def _plan_joint(M: np.ndarray, axis: np.ndarray) -> _JointPlan:
    hits = np.flatnonzero(np.abs(axis) == 1.0)
    principal = int(hits[0]) if hits.size == 1 else -1
    return _JointPlan(M.copy(), axis.copy(), principal, float(axis[principal]) if principal >= 0 else 0.0)


@dataclass(frozen=True, eq=False)
class TorchChain:
    """A revolute chain as torch tensors, with batched FK and LOCAL tip Jacobians.

    Attributes:
        joint_names: the chain's joints, base to tip.
        placements: (n_joints, 4, 4) joint frame in its parent joint frame at
            zero angle (the first in the base frame) [m].
        axes: (n_joints, 3) unit rotation axes in each joint's own frame.
        T_last_tip: (4, 4) tip frame in the last joint's frame [m].

    The fast path reads the chain's numbers as they were at construction
    (skipping identity rotations and exact zeros, turning principal axes by
    two rows) under ``torch.inference_mode``. While ``placements``, ``axes``
    or ``T_last_tip`` require grad, or once they were changed in place, every
    product is taken from the tensors themselves instead, so autograd
    differentiates through the link parameters (tests: against finite
    differences).
    """

    joint_names: tuple[str, ...]
    placements: torch.Tensor
    axes: torch.Tensor
    T_last_tip: torch.Tensor
    _plan: tuple[_JointPlan, ...] = field(repr=False)
    _tip: np.ndarray = field(repr=False)  # T_last_tip as numbers
    _versions: tuple[int, ...] = field(repr=False)

    @classmethod
    def from_chain(
        cls, chain: Chain, dtype: torch.dtype = torch.float64, device: str | torch.device = "cpu"
    ) -> TorchChain:
        """The chain's placements and axes as tensors of ``dtype`` on ``device`` (revolute joints only)."""
        if chain.prismatic.any():
            from optcal.errors import ModelError

            raise ModelError(
                f"{chain.name}: the torch backend computes revolute chains only and joint "
                f"{chain.joint_names[int(chain.prismatic.argmax())]} is prismatic; use backend='numpy'"
            )
        return cls._build(chain.joint_names, chain.placements, chain.axes, chain.T_last_tip, dtype, device)

    @classmethod
    def _build(
        cls,
        joint_names: Sequence[str],
        placements: npt.ArrayLike,
        axes: npt.ArrayLike,
        T_last_tip: npt.ArrayLike,
        dtype: torch.dtype,
        device: str | torch.device,
    ) -> TorchChain:
        placements = np.array(placements, dtype=float)
        axes = np.array(axes, dtype=float)
        T_last_tip = np.array(T_last_tip, dtype=float)
        if placements.ndim != 3 or placements.shape[1:] != (4, 4) or axes.shape != (placements.shape[0], 3):
            raise ArgumentError(
                "placements", f"must be (n, 4, 4) and axes (n, 3), got {placements.shape} and {axes.shape}"
            )
        tensors = [
            torch.as_tensor(a, dtype=dtype, device=device).clone() for a in (placements, axes, T_last_tip)
        ]
        return cls(
            tuple(joint_names),
            tensors[0],
            tensors[1],
            tensors[2],
            _plan=tuple(_plan_joint(M, a) for M, a in zip(placements, axes, strict=True)),
            _tip=T_last_tip,
            _versions=tuple(x._version for x in tensors),
        )

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def dtype(self) -> torch.dtype:
        return self.placements.dtype

    @property
    def device(self) -> torch.device:
        return self.placements.device

    def to(self, dtype: torch.dtype | None = None, device: str | torch.device | None = None) -> TorchChain:
        """A copy (no grad) with the current numbers in another dtype and/or on another device."""

        def numbers(x: torch.Tensor) -> np.ndarray:
            return x.detach().to("cpu", torch.float64).numpy()

        return TorchChain._build(
            self.joint_names,
            numbers(self.placements),
            numbers(self.axes),
            numbers(self.T_last_tip),
            dtype or self.dtype,
            device or self.device,
        )

    # ------------------------------------------------------------------ public
    def fk(self, t_rad: npt.ArrayLike | torch.Tensor) -> torch.Tensor:
        """``T_base_tip`` (N, 4, 4) at joint angles ``t_rad`` (N, n_joints) [rad]."""
        return self._run(t_rad, jacobian=False)[0]

    def fk_jacobian(self, t_rad: npt.ArrayLike | torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(T_base_tip (N, 4, 4), J_local (N, 6, n_joints))`` at ``t_rad`` (N, n_joints) [rad].

        ``J_local[i, :, k]`` is the twist ``[v; w]`` of the tip frame in its
        own axes per rad of joint k ([m/rad], [rad/rad]).
        """
        T, J = self._run(t_rad, jacobian=True)
        if J is None:  # never: the pass was asked for the Jacobian
            raise RuntimeError("the Jacobian pass returned no Jacobian")
        return T, J

    # ----------------------------------------------------------------- helpers
    def _angles(self, t_rad: npt.ArrayLike | torch.Tensor) -> torch.Tensor:
        t = torch.as_tensor(t_rad, dtype=self.dtype, device=self.device)
        if t.ndim != 2 or t.shape[1] != self.n_joints:
            raise ArgumentError("t_rad", f"must have shape (N, {self.n_joints}), got {tuple(t.shape)}")
        return t

    def _needs_graph(self, t: torch.Tensor) -> bool:
        """Whether the products must come from the tensors (grad wanted, or numbers changed)."""
        tensors = (self.placements, self.axes, self.T_last_tip)
        if any(x.requires_grad for x in tensors) or tuple(x._version for x in tensors) != self._versions:
            return True
        return t.requires_grad and torch.is_grad_enabled()

    def _run(
        self, t_rad: npt.ArrayLike | torch.Tensor, jacobian: bool
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        t = self._angles(t_rad)
        if self._needs_graph(t):  # out-of-place products of the tensors: autograd sees every one
            return graph_pass(self.placements, self.axes, self.T_last_tip, t, jacobian)
        N, n = t.shape
        with torch.inference_mode():
            T = torch.empty((N, 4, 4), dtype=self.dtype, device=self.device)
            J = torch.empty((N, 6, n), dtype=self.dtype, device=self.device) if jacobian else None
            # on a CPU, passes of _CHUNK poses keep the intermediates in cache; a GPU takes all at once
            step = max(1, N if self.device.type != "cpu" else min(N, _CHUNK))
            work = _Workspace(step, n, jacobian, self.dtype, self.device)
            for start in range(0, N, step):
                sl = slice(start, start + step)
                _fast_pass(self, t[sl], work, T[sl], None if J is None else J[sl])
        return T, J


class _Workspace:
    """Buffers of one pass, components first (batch last), reused from pass to pass."""

    def __init__(self, N: int, n: int, jacobian: bool, dtype: torch.dtype, device: torch.device) -> None:
        self.frame = torch.empty((4, 4, N), dtype=dtype, device=device)
        self.tmp = torch.empty((4, N), dtype=dtype, device=device)
        self.cs = torch.empty((2, n, N), dtype=dtype, device=device)
        self.jac = torch.empty((n, 6, N), dtype=dtype, device=device) if jacobian else None


def _fast_pass(
    chain: TorchChain, t: torch.Tensor, work: _Workspace, T_out: torch.Tensor, J_out: torch.Tensor | None
) -> None:
    """FK (and the Jacobian) of one batch into ``T_out`` (N, 4, 4) and ``J_out`` (N, 6, n).

    Tip to base: ``B_k = Rot_k(t_k) M_(k+1) ... Rot_(n-1) L`` (the tip in
    joint k's frame) by left products, which act on rows; rows (4, N) of
    ``B`` hold rotation and position together. ``M_0 B_0`` is
    ``T_base_tip`` and joint k's LOCAL column is ``Ad(B_k^-1) [0; a_k]``:
    ``w = R^T a``, ``v = R^T (a x p)``. The chain's constants enter as
    Python floats (exact zeros skipped); a principal-axis turn mixes two rows.
    """
    N = t.shape[0]
    B = work.frame[..., :N]  # (4, 4, N)
    tmp = work.tmp[..., :N]
    cos, sin = work.cs[0, :, :N], work.cs[1, :, :N]
    torch.cos(t.T, out=cos)
    torch.sin(t.T, out=sin)
    L = chain._tip
    for r in range(4):
        for q in range(4):
            B[r, q].fill_(float(L[r, q]))
    jac = work.jac[..., :N] if J_out is not None and work.jac is not None else None
    for k in range(chain.n_joints - 1, -1, -1):
        plan = chain._plan[k]
        c, s = cos[k], sin[k]
        if plan.principal >= 0:
            i = plan.principal
            j, m = (i + 1) % 3, (i + 2) % 3
            if plan.sign < 0:
                s = torch.neg(s)
            # Rot(e_i, t) on the left: row j <- c B_j - s B_m, row m <- s B_j + c B_m
            Bj, Bm = B[j], B[m]
            torch.mul(Bj, s, out=tmp)
            Bj.mul_(c).addcmul_(Bm, s, value=-1.0)
            Bm.mul_(c).add_(tmp)
            if jac is not None:
                R, p = B[:3, :3], B[:3, 3]
                col = jac[k]
                # w = sign R^T e_i (row i of R); v = sign R^T (e_i x p) = sign (p_j R_m - p_m R_j)
                torch.mul(R[i], plan.sign, out=col[3:])
                v = col[:3]
                torch.mul(R[m], p[j], out=v)
                v.addcmul_(R[j], p[m], value=-1.0)
                if plan.sign < 0:
                    v.neg_()
        else:
            _left_axis_turn_(B, plan.axis, c, s)
            if jac is not None:
                R, p = B[:3, :3], B[:3, 3]
                a = plan.axis
                u = torch.stack(
                    [a[1] * p[2] - a[2] * p[1], a[2] * p[0] - a[0] * p[2], a[0] * p[1] - a[1] * p[0]]
                )
                col = jac[k]
                torch.mul(R[0], float(a[0]), out=col[3:])
                col[3:].add_(R[1], alpha=float(a[1])).add_(R[2], alpha=float(a[2]))
                torch.mul(R[0], u[0], out=col[:3])
                col[:3].addcmul_(R[1], u[1]).addcmul_(R[2], u[2])
        _left_constant_(B, plan.placement)
    T_out.copy_(B.permute(2, 0, 1))
    if jac is not None and J_out is not None:
        J_out.copy_(jac.permute(2, 1, 0))


def _left_constant_(B: torch.Tensor, M: np.ndarray) -> None:
    """``B <- M B`` in place for a constant rigid transform M (4, 4) (zeros skipped)."""
    if not np.array_equal(M[:3, :3], np.eye(3)):
        old = B[:3].clone()
        for r in range(3):
            row = B[r]
            first = True
            for c in range(3):
                if M[r, c] == 0.0:
                    continue
                if first:
                    torch.mul(old[c], float(M[r, c]), out=row)
                    first = False
                else:
                    row.add_(old[c], alpha=float(M[r, c]))
            if first:
                row.zero_()
    for r in range(3):
        if M[r, 3] != 0.0:
            B[r, 3].add_(float(M[r, 3]))


def _left_axis_turn_(B: torch.Tensor, axis: np.ndarray, c: torch.Tensor, s: torch.Tensor) -> None:
    """``B <- Rot(axis, t) B`` in place for a general unit axis: (I + s K + (1 - c) K^2) B."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    KK = K @ K
    old = B[:3].clone()
    for r in range(3):
        row = B[r]
        for q in range(3):
            if K[r, q] != 0.0:
                row.addcmul_(old[q], s, value=float(K[r, q]))
            if KK[r, q] != 0.0:
                row.addcmul_(old[q], 1.0 - c, value=float(KK[r, q]))


# ---------------------------------------------------------------------- numpy in, numpy out
_CACHE: weakref.WeakKeyDictionary[Chain, dict[tuple[torch.dtype, str], TorchChain]] = (
    weakref.WeakKeyDictionary()
)
_CACHE_LOCK = threading.Lock()


def _cached(chain: Chain, dtype: torch.dtype, device: str | torch.device) -> TorchChain:
    key = (dtype, str(torch.device(device)))
    with _CACHE_LOCK:
        per_chain = _CACHE.setdefault(chain, {})
        tc = per_chain.get(key)
        if tc is None:
            tc = per_chain[key] = TorchChain.from_chain(chain, dtype=dtype, device=device)
    return tc


def _to_numpy(x: torch.Tensor) -> np.ndarray:
    return x.detach().to("cpu", torch.float64).numpy()


def fk_torch(chain: Chain, t_rad: npt.ArrayLike, device: str | torch.device = "cpu") -> np.ndarray:
    """``T_base_tip`` (N, 4, 4) float64 numpy at ``t_rad`` (N, n_joints) [rad], by torch."""
    t = np.asarray(t_rad, dtype=float)
    return _to_numpy(_cached(chain, torch.float64, device).fk(torch.from_numpy(t)))


def fk_jacobian_torch(
    chain: Chain, t_rad: npt.ArrayLike, device: str | torch.device = "cpu"
) -> tuple[np.ndarray, np.ndarray]:
    """``(T_base_tip (N, 4, 4), J_local (N, 6, n_joints))`` float64 numpy, by torch.

    The :class:`TorchChain` of ``chain`` is built once per (chain, device)
    and cached while the chain lives (what ``backend="torch"`` of
    :func:`optcal.kinematics.forward_kinematics.fk_jacobian` calls).
    """
    t = np.asarray(t_rad, dtype=float)
    T, J = _cached(chain, torch.float64, device).fk_jacobian(torch.from_numpy(t))
    return _to_numpy(T), _to_numpy(J)
