"""Reachability of a spherical-shoulder, spherical-wrist arm: its closed form swept over the elbow angle.

For every target the sweep ranks the solutions of every branch over a grid of
elbow angles psi (in float32: it only ranks; exactly only where cheap bounds
leave the maximum possible) and keeps the one with the most
margin to the joint limits, recomputed exactly in float64; poses the elbow
alone decides (out of reach, or neither elbow sign within the limits) skip the
sweep. The answer is a :class:`optcal.planners.reachability.reachability.Reachability`.
"""

from __future__ import annotations

import numpy as np

from optcal.errors import ArgumentError
from optcal.planners.reachability.ik_vectors import ATAN_APPROX_TOL, joint_margin, wrap_angle
from optcal.planners.reachability.reachability import (
    Reachability,
    check_flange_poses,
    check_joint_limits,
    checked_reachability,
)
from optcal.planners.reachability.spherical_arm_ik import (
    SWEEP_DTYPE,
    PreparedPoses,
    SphericalArm,
    check_chunk_size,
)

__all__ = ["reachability"]

_BLOCK = 256  # poses per psi sweep: keeps its (poses x 2 x n_psi) arrays in cache (128: 10 % slower)
PRETEST = True  # rank by the libm-free bounds first, exact margins only where the maximum may be


def _reach_block(
    arm: SphericalArm, prep: PreparedPoses, psi: np.ndarray, mid: np.ndarray, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best margin (n,) [rad] per pose of a block over the sweep, its elbow branch and psi.

    Margins only (-inf where no solution exists); locked elements are
    recomputed exactly, the winners later by :func:`_reach_winners`.
    """
    n = prep.q4.shape[0]
    m4 = joint_margin(prep.q4, mid[3], half[3])  # (n, 2); NaN: no q4
    m4[np.isnan(m4)] = -np.inf
    with np.errstate(invalid="ignore"):
        vals = arm._sweep_values(prep, psi, SWEEP_DTYPE)
        inner = _inner_margins(arm, prep, vals, psi, mid, half, candidates=PRETEST)
    # total = min(m4, inner) with ties (the psi-independent elbow margin binds) going to the psi
    # that leaves the other joints the most room: within an elbow branch that is always the psi
    # of the largest inner margin, so only the two branches' best are compared
    m_arg = np.argmax(inner, axis=2)  # (n, 2)
    rows = np.arange(n)[:, None]
    inner_best = inner[rows, np.arange(2), m_arg].astype(float)
    total = np.fmin(m4, inner_best)  # (n, 2); -inf where there is no q4
    e = np.where(
        (total[:, 1] > total[:, 0]) | ((total[:, 1] == total[:, 0]) & (inner_best[:, 1] > inner_best[:, 0])),
        1,
        0,
    )
    top = total[rows[:, 0], e]
    return top, e, psi[m_arg[rows[:, 0], e]]


def _inner_margins(
    arm: SphericalArm,
    prep: PreparedPoses,
    vals: np.ndarray,
    psi: np.ndarray,
    mid: np.ndarray,
    half: np.ndarray,
    candidates: bool = True,
) -> np.ndarray:
    """(n, 2, M): margin of all joints but the elbow per element, as the sweep ranks it.

    max over (shoulder, wrist) branches of min(m4, ms, mw) = min(m4, max ms, max mw); locked
    elements recomputed exactly. With ``candidates`` (and groups :meth:`SphericalGroup.margin_bound`
    serves) only the elements that may hold the maximum of their (pose, elbow branch) are
    computed, the others are -inf: an element within ``ATAN_APPROX_TOL`` of its margin cannot
    be the maximum unless its bound is within twice that of the largest bound, so the maximum's
    value and its first index along psi are the full computation's, bit for bit.
    """
    s_bound = arm._shoulder.margin_bound(vals[:5], mid[:3], half[:3]) if candidates else None
    w_bound = arm._wrist.margin_bound(vals[5:], mid[4:], half[4:]) if s_bound is not None else None
    cand: tuple[np.ndarray, ...] | None = None
    inner = vals
    if s_bound is not None and w_bound is not None:
        bound = np.minimum(s_bound[0], w_bound[0])
        free = ~(s_bound[1] | w_bound[1] | np.isnan(bound))
        top = np.max(np.where(free, bound, -np.inf), axis=2, keepdims=True)
        flat = np.flatnonzero(~free | (bound >= top - 2.0 * ATAN_APPROX_TOL))  # 1.5 % of the sweep here
        inner = vals.reshape(10, -1)[:, flat]
        M = vals.shape[3]
        cand = (flat // (2 * M), flat // M % 2, flat % M)
    ms, s_lock = arm._shoulder.best_margin(inner[:5], mid[:3], half[:3])
    mw, w_lock = arm._wrist.best_margin(inner[5:], mid[4:], half[4:])
    if s_lock.any() or w_lock.any():
        locked = np.nonzero(s_lock | w_lock)
        at = locked if cand is None else tuple(c[locked] for c in cand)
        m_s, m_w, _ = _branch_margins(arm, prep, at[0], at[1], psi[at[2]], mid, half)
        ms[locked], mw[locked] = m_s.max(axis=0), m_w.max(axis=0)
    inner = np.minimum(ms, mw, out=ms)
    if cand is None:
        return inner
    full = np.full(vals.shape[1:], -np.inf, dtype=inner.dtype)
    full.reshape(-1)[flat] = inner
    return full


def _reach_winners(
    arm: SphericalArm, prep: PreparedPoses, e: np.ndarray, psi: np.ndarray, mid: np.ndarray, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The exact solution (n, 7) [rad] and margin (n,) of each pose's winning (elbow branch, psi)."""
    rows = np.arange(prep.q4.shape[0])
    m_s, m_w, (q4, sh, wr) = _branch_margins(arm, prep, rows, e, psi, mid, half)
    s, w = np.argmax(m_s, axis=0), np.argmax(m_w, axis=0)
    q = np.stack([t[s, rows] for t in sh] + [q4] + [t[w, rows] for t in wr], axis=1)
    q = mid + wrap_angle(q - mid)
    return np.min(half - np.abs(q - mid), axis=1), q


def _branch_margins(
    arm: SphericalArm,
    prep: PreparedPoses,
    n: np.ndarray,
    e: np.ndarray,
    psi: np.ndarray,
    mid: np.ndarray,
    half: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]]:
    """Exact margins (2, K) of the shoulder and wrist branches of K elements, and their angles."""
    q4, sh, wr = arm._element_angles(prep, n, e, psi)
    out = []
    for angles, idx in ((sh, (0, 1, 2)), (wr, (4, 5, 6))):
        m = np.min([joint_margin(t, mid[k], half[k]) for t, k in zip(angles, idx, strict=True)], axis=0)
        m[np.isnan(m)] = -np.inf
        out.append(m)
    return out[0], out[1], (q4, sh, wr)


def reachability(
    arm: SphericalArm,
    T_base_flange: np.ndarray,
    lower_rad: np.ndarray,
    upper_rad: np.ndarray,
    margin_rad: float = 0.0,
    n_psi: int = 72,
    chunk_size: int = 8192,
) -> Reachability:
    """Exact reachability of flange poses (N, 4, 4) within ``[lower + margin, upper - margin]`` (7,) [rad].

    Sweeps the elbow angles ``psi_k = -pi + 2 pi k / n_psi`` and all 8
    branches; keeps, per pose, the solution with the most margin (ties, as
    when the elbow's margin binds, go to the one leaving the other joints
    the most). The sweep ranks solutions in float32 (4x faster; near-locks
    are recomputed in float64), so the kept solution is the grid's best to
    ~1e-7 rad; it is then recomputed in float64 and its margin is exact.
    Poses the elbow angle alone decides (out of reach, or neither elbow
    sign within the limits) skip the sweep. A pose is out of
    reach (reason 1) when no branch solves it at any psi, e.g. the wrist
    point is too far from or too close to the shoulder (``arm.reach_m``);
    joint limits (reason 2) when solutions exist but none on the psi grid
    keeps the margin. Poses are prepared ``chunk_size`` at a time (about
    1 kB each) and swept 256 at a time (a few MB of work arrays at
    ``n_psi = 72``); the results do not depend on ``chunk_size``. Each
    sweep first bounds every element's margin without a libm call and
    computes the exact float32 margins only where its pose's maximum may
    be (:func:`_inner_margins`): the same ranking, at a fraction of the cost.
    """
    T = check_flange_poses(T_base_flange)
    lo, hi, margin = check_joint_limits(lower_rad, upper_rad, margin_rad, 7)
    if int(n_psi) < 1:
        raise ArgumentError("n_psi", f"must be a positive integer, got {n_psi}")
    psi = np.linspace(-np.pi, np.pi, int(n_psi), endpoint=False)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    step = check_chunk_size(chunk_size)
    with np.errstate(invalid="ignore"):
        q4, v0 = arm._elbow_angles(T)
    best, q = _elbow_verdicts(arm, q4, mid, half, margin)
    live = np.flatnonzero(np.isnan(best))
    for start in range(0, live.size, step):
        rows = live[start : start + step]
        prep = arm._prepare(T[rows], (q4[rows], v0[rows]))
        results = [
            _reach_block(arm, prep.rows(slice(k, k + _BLOCK)), psi, mid, half)
            for k in range(0, rows.size, _BLOCK)
        ]
        top, e, psi_best = (np.concatenate(r) for r in zip(*results, strict=True))
        m_chunk, q[rows] = _reach_winners(arm, prep, e, psi_best, mid, half)
        best[rows] = np.where(np.isfinite(top), m_chunk, -np.inf)
    return checked_reachability(arm.chain, q, T, best, margin)


def _elbow_verdicts(
    arm: SphericalArm, q4: np.ndarray, mid: np.ndarray, half: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Margins (N,) and solutions (N, 7) of the poses their elbow angles q4 (N, 2) alone decide;
    NaN margins: sweep these.

    The elbow angle is fixed by the pose: no q4 is out of reach (-inf);
    where neither q4 keeps the margin, and both spherical groups solve any
    rotation (Euler form), solutions exist at every psi but none within the
    limits (the elbow's margin, below ``margin``).
    """
    m4 = np.fmax(*(joint_margin(q4, mid[3], half[3])).T)  # NaN only where both branches are NaN
    best = np.full(q4.shape[0], np.nan)
    best[np.isnan(m4)] = -np.inf
    if arm._shoulder.euler and arm._wrist.euler:
        short = m4 < margin
        best[short] = m4[short]
    return best, np.full((q4.shape[0], 7), np.nan)
