"""Numeric inverse kinematics for any measurer chain: batched, bounded, multi-start Levenberg-Marquardt.

The generic fallback of :func:`optcal.planners.reachability.measurer.measurer_reachability`
for arms outside the closed-form class (and the baseline the closed form is
checked against). Every target is started from ``n_seeds`` uniform seeds and
all (target, seed) pairs iterate together, vectorised::

    r(q) = [R_tᵀ (p(q) - p_t);  Log(R_tᵀ R(q))]     (position [m], rotation vector [rad])
    (JᵀJ + λ diag(JᵀJ)) dq = -Jᵀ r,  q <- clip(q + dq, lower, upper)

with the analytic Jacobian of :func:`optcal.kinematics.forward_kinematics.fk_jacobian`
(``dr_p = R_tᵀ R J_v``, ``dr_R = Jr⁻¹(r_R) J_ω``). A joint at a bound whose
step points outward is held (projected LM with an active set), λ per pair is
lowered after a step that lowers the cost and raised after one that does not.
"""

from __future__ import annotations

import numpy as np

from optcal.errors import ArgumentError
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk_jacobian
from optcal.kinematics.rigid_motion import log_so3, right_jacobian_inv_so3
from optcal.planners.reachability.reachability import (
    Reachability,
    check_flange_poses,
    check_joint_limits,
    reachability_result,
)

__all__ = ["CONVERGED_M_RAD", "numeric_reachability"]

CONVERGED_M_RAD = 1e-6
"""A seed succeeds when its position error [m] and rotation error [rad] are both below this."""

_DONE_COST = 1e-20  # squared residual at which a pair stops iterating (errors ~1e-10)
_LAMBDA_START, _LAMBDA_STALL = 1e-3, 1e8
_BATCH_PAIRS = 4096  # (target, seed) pairs per batch: FK work arrays of a few MB


def _residuals(
    chain: Chain, q: np.ndarray, R_t: np.ndarray, p_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Residuals (B, 6) and their Jacobians (B, 6, n) at configurations q (B, n)."""
    F, J = fk_jacobian(chain, q)
    R_t_T = np.swapaxes(R_t, 1, 2)
    R_err = R_t_T @ F[:, :3, :3]
    phi = log_so3(R_err)
    r = np.concatenate([np.einsum("bij,bj->bi", R_t_T, F[:, :3, 3] - p_t), phi], axis=1)
    Jr = np.concatenate([R_err @ J[:, :3], right_jacobian_inv_so3(phi) @ J[:, 3:]], axis=1)
    return r, Jr


def _solve(
    chain: Chain, T: np.ndarray, q0: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float, max_iter: int
) -> tuple[np.ndarray, np.ndarray]:
    """Final configurations (B, n) of projected LM from q0 (B, n) toward targets T (B, 4, 4), and
    their residuals (B, 6)."""
    q = np.clip(q0, lo, hi)
    R_t, p_t = T[:, :3, :3], T[:, :3, 3]
    r, J = _residuals(chain, q, R_t, p_t)
    cost = np.einsum("bi,bi->b", r, r)
    lam = np.full(q.shape[0], _LAMBDA_START)
    live = np.flatnonzero(cost > _DONE_COST)
    n = q.shape[1]
    eye = np.eye(n, dtype=bool)
    for _ in range(max_iter):
        if live.size == 0:
            break
        Jl, rl, ql = J[live], r[live], q[live]
        H = np.swapaxes(Jl, 1, 2) @ Jl
        g = np.einsum("bij,bi->bj", Jl, rl)
        held = ((ql <= lo) & (g > 0)) | ((ql >= hi) & (g < 0))  # at a bound, the step points out
        d = np.diagonal(H, axis1=1, axis2=2)
        A = H + (lam[live, None] * (d + 1e-12))[:, :, None] * eye
        A = np.where(held[:, :, None] | held[:, None, :], eye, A)
        step = -np.linalg.solve(A, np.where(held, 0.0, g)[..., None])[..., 0]
        q_try = np.clip(ql + step, lo, hi)
        r_try, J_try = _residuals(chain, q_try, R_t[live], p_t[live])
        cost_try = np.einsum("bi,bi->b", r_try, r_try)
        better = cost_try < cost[live]
        acc = live[better]
        q[acc], r[acc], J[acc], cost[acc] = q_try[better], r_try[better], J_try[better], cost_try[better]
        lam[acc] = np.maximum(lam[acc] * 0.3, 1e-12)
        lam[live[~better]] *= 10.0
        live = live[(cost[live] > _DONE_COST) & (lam[live] < _LAMBDA_STALL)]
    return q, r


def _converged(r: np.ndarray) -> np.ndarray:
    return (np.linalg.norm(r[:, :3], axis=1) < CONVERGED_M_RAD) & (
        np.linalg.norm(r[:, 3:], axis=1) < CONVERGED_M_RAD
    )


def _multistart(
    chain: Chain,
    T: np.ndarray,
    seeds: np.ndarray,
    lo: np.ndarray | float,
    hi: np.ndarray | float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Final configurations (N, S, n) and success (N, S) of every (target, seed) pair."""
    N, S, n = seeds.shape
    q = np.empty((N * S, n))
    ok = np.empty(N * S, dtype=bool)
    T_pairs = np.repeat(T, S, axis=0)
    flat = seeds.reshape(-1, n)
    for start in range(0, N * S, _BATCH_PAIRS):
        sl = slice(start, start + _BATCH_PAIRS)
        q[sl], r = _solve(chain, T_pairs[sl], flat[sl], lo, hi, max_iter)
        ok[sl] = _converged(r)
    return q.reshape(N, S, n), ok.reshape(N, S)


def numeric_reachability(
    chain: Chain,
    T_base_flange: np.ndarray,
    lower_rad: np.ndarray,
    upper_rad: np.ndarray,
    margin_rad: float = 0.0,
    n_seeds: int = 8,
    seed: int = 0,
    max_iter: int = 100,
) -> Reachability:
    """Reachability of flange poses (N, 4, 4) within ``[lower + margin, upper - margin]`` (n,) [rad].

    Multi-start projected Levenberg-Marquardt (module docstring) from
    ``n_seeds`` uniform seeds per pose inside those bounds, at most
    ``max_iter`` steps; a seed succeeds when the position error is below
    1e-6 m and the rotation error below 1e-6 rad, and the success with the
    most margin is kept. When none succeeds, the same seeds are run without
    limits: success there gives reason 2 (joint limits), failure reason 1
    (out of reach) -- as far as the seeds found.
    """
    T = check_flange_poses(T_base_flange)
    n = chain.n_joints
    lo, hi, margin = check_joint_limits(lower_rad, upper_rad, margin_rad, n)
    if int(n_seeds) < 1:
        raise ArgumentError("n_seeds", f"must be a positive integer, got {n_seeds}")
    if int(max_iter) < 1:
        raise ArgumentError("max_iter", f"must be a positive integer, got {max_iter}")
    b_lo, b_hi = lo + margin, hi - margin
    seeds = np.random.default_rng(seed).uniform(b_lo, b_hi, size=(T.shape[0], int(n_seeds), n))
    q, success = _multistart(chain, T, seeds, b_lo, b_hi, int(max_iter))
    m = np.where(success, np.min(np.minimum(q - lo, hi - q), axis=2), -np.inf)
    best = np.argmax(m, axis=1)
    rows = np.arange(T.shape[0])
    ok = np.asarray(success.any(axis=1))
    reachable = ok.copy()
    rest = np.flatnonzero(~ok)
    if rest.size:
        _, free_success = _multistart(chain, T[rest], seeds[rest], -np.inf, np.inf, int(max_iter))
        reachable[rest] = free_success.any(axis=1)
    return reachability_result(ok, q[rows, best], m[rows, best], reachable)
