"""The answer of a reachability query: which flange poses a measurer reaches within its limits.

Shared by the closed form (:mod:`.spherical_arm_ik`), the numeric IK
(:mod:`.numeric_ik`) and the torch sweep (:mod:`.torch_reachability`): the
result type, the checks of their inputs, and the check that every returned
solution reproduces its target.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError, SolverError
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import log_so3, matmul3

ForwardKinematics = Callable[[Chain, np.ndarray], np.ndarray]
"""``T_base_tip`` (N, 4, 4) of a chain at joint values (N, n): :func:`~optcal.kinematics.forward_kinematics.fk` or a twin."""

__all__ = [
    "REASONS",
    "Reachability",
    "check_flange_poses",
    "check_joint_limits",
    "checked_reachability",
    "reachability_result",
]

REASONS: dict[int, str] = {0: "ok", 1: "out of reach", 2: "joint limits"}
"""Words of :attr:`Reachability.reason` codes."""

_SOLUTION_TOL = 1e-9  # [m] and [rad]: a closed-form solution that misses the target by more is a bug


@dataclass(frozen=True, eq=False)
class Reachability:
    """Which flange poses an arm can reach within its limits, and how.

    Attributes:
        ok: (N,) a solution within ``[lower + margin, upper - margin]`` exists.
        q_rad: (N, 7) the solution with the most margin [rad] (nearest the middle
            of the limits modulo 2 pi); NaN rows where not ok.
        margin_rad: (N,) min over joints of that solution's distance to the
            limits [rad]; -inf where not ok.
        reason: (N,) code, words in :data:`REASONS` (0 ok, 1 out of reach, 2 joint limits).
    """

    ok: np.ndarray
    q_rad: np.ndarray
    margin_rad: np.ndarray
    reason: np.ndarray

    @property
    def reason_words(self) -> tuple[str, ...]:
        """:attr:`reason` as words, one per pose."""
        return tuple(REASONS[int(k)] for k in self.reason)


def check_flange_poses(T_base_flange: npt.ArrayLike) -> np.ndarray:
    T = np.asarray(T_base_flange, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ArgumentError("T_base_flange", f"must have shape (N, 4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        row = int(np.flatnonzero(~np.isfinite(T).all(axis=(1, 2)))[0])
        raise ArgumentError("T_base_flange", f"is not finite at row {row}")
    R = T[:, :3, :3]
    err = np.abs(matmul3(np.swapaxes(R, 1, 2), R) - np.eye(3)).max(axis=(1, 2))
    det = np.einsum("ni,ni->n", np.cross(R[:, :, 0], R[:, :, 1]), R[:, :, 2])
    bad = np.flatnonzero((err > 1e-6) | (det < 0) | np.any(T[:, 3] != [0, 0, 0, 1], axis=1))
    if bad.size:
        raise ArgumentError(
            "T_base_flange",
            f"is not a rigid transform at row {bad[0]} (rotation part not orthonormal to 1e-6, or last row "
            "not [0, 0, 0, 1])",
        )
    off = np.flatnonzero(err > 1e-13)
    if off.size:  # nearest rotation: the closed form reproduces an exact rigid motion
        T = T.copy()
        U, _, Vt = np.linalg.svd(R[off])
        T[off, :3, :3] = U @ Vt
    return T


def check_joint_limits(
    lower_rad: npt.ArrayLike, upper_rad: npt.ArrayLike, margin_rad: float, n: int
) -> tuple[np.ndarray, np.ndarray, float]:
    lo = np.asarray(lower_rad, dtype=float)
    hi = np.asarray(upper_rad, dtype=float)
    if lo.shape != (n,) or hi.shape != (n,):
        raise ArgumentError("lower_rad", f"and upper_rad must have shape ({n},), got {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        bad = int(np.flatnonzero(~(np.isfinite(lo) & np.isfinite(hi)))[0])
        raise ArgumentError(
            "lower_rad", f"and upper_rad, joint {bad + 1}: the limits must be finite (a joint that turns freely: -pi, pi)"
        )
    margin = float(margin_rad)
    if not np.isfinite(margin) or margin < 0.0:
        raise ArgumentError("margin_rad", f"must be finite and >= 0, got {margin_rad}")
    narrow = np.flatnonzero(hi - lo < 2.0 * margin)
    if narrow.size:
        raise ArgumentError(
            "margin_rad", f"is more than half the range of joint {narrow[0] + 1}: upper_rad - lower_rad < 2 * margin_rad"
        )
    return lo, hi, margin


def _pose_errors(
    chain: Chain, q: np.ndarray, T: np.ndarray, fk_fn: ForwardKinematics = fk
) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and rotation [rad] errors (N,) of ``fk_fn(q)`` against ``T``."""
    F = fk_fn(chain, q)
    dp = np.linalg.norm(F[:, :3, 3] - T[:, :3, 3], axis=1)
    dR = np.linalg.norm(log_so3(matmul3(np.swapaxes(T[:, :3, :3], 1, 2), F[:, :3, :3])), axis=1)
    return dp, dR


def reachability_result(
    ok: np.ndarray, q: np.ndarray, margin: np.ndarray, reachable: np.ndarray
) -> Reachability:
    q = np.where(ok[:, None], q, np.nan)
    margin = np.where(ok, margin, -np.inf)
    reason = np.where(ok, 0, np.where(reachable, 2, 1)).astype(np.int8)
    return Reachability(ok=ok, q_rad=q, margin_rad=margin, reason=reason)


def checked_reachability(
    chain: Chain, q: np.ndarray, T: np.ndarray, best: np.ndarray, margin: float, fk_fn: ForwardKinematics = fk
) -> Reachability:
    """The :class:`Reachability` of closed-form solutions ``q`` with margins ``best``
    (-inf = unreachable), after checking every solution reproduces its target by
    ``fk_fn`` (a miss is a bug, raised loudly)."""
    reachable = np.isfinite(best)
    ok = reachable & (best >= margin)
    if np.any(ok):  # the solutions returned (the others are NaN'd)
        dp, dR = _pose_errors(chain, q[ok], T[ok], fk_fn)
        worst = int(np.argmax(np.maximum(dp, dR)))
        if not max(dp[worst], dR[worst]) <= _SOLUTION_TOL:
            row = int(np.flatnonzero(ok)[worst])
            raise SolverError(
                f"closed-form IK of pose {row} misses it by {dp[worst]:.2e} m / {dR[worst]:.2e} rad "
                "(a bug: please report the pose)"
            )
    return reachability_result(ok, q, best, reachable)
