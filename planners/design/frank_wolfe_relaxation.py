"""Frank-Wolfe on the D-optimal relaxation: pairwise and away steps on a working set, certified on the whole pool.

For pools of 1e4-1e5+ candidates where a conic solve is too large
(:func:`optcal.planners.design.design_bound.d_optimal_bound`, ``method="frank-wolfe"``).
Works on whitened blocks (``M_ref = I``); every returned weight vector is certified by
:func:`~optcal.planners.design.relaxation_certificate.certificate` on the full pool.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from optcal.planners.design.relaxation_certificate import (
    certificate,
    inverse_factor,
    relaxation_gradient,
    weighted_gram,
)

__all__ = ["Gradient", "frank_wolfe", "information_gradient"]

Gradient = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``gradient(A (n, r, m), F (n, m²), L⁻¹ (m, m)) -> ∇f (n,)`` on Frank-Wolfe's working set."""

# Weights this close to 0 or 1 are snapped there (keeps the face of w, hence away steps, exact).
_SNAP = 1e-12
# Frank-Wolfe's working set starts with this many candidates per pose of the design (and >= 256).
_WORKING_PER_POSE = 8


def _line_search(mu: np.ndarray, step_max: float) -> tuple[float, float]:
    """Maximise ``φ(γ) = Σ log(1 + γ μ)`` on [0, step_max]; returns (γ, φ(γ)). φ'(0) > 0 assumed."""
    den = 1.0 + step_max * mu
    if den.min() > 0 and float((mu / den).sum()) >= 0:
        step = step_max
    else:
        mu2 = mu**2
        lo, hi = 0.0, step_max
        step = 0.5 * step_max
        for _ in range(100):
            den = 1.0 + step * mu
            s = -math.inf if den.min() <= 0 else float((mu / den).sum())
            if s > 0:
                lo = step
            else:
                hi = step
            curv = float((mu2 / den**2).sum())
            newton = step + s / curv if math.isfinite(s) and curv > 0 else -1.0
            step = newton if lo < newton < hi else 0.5 * (lo + hi)
            if hi - lo <= 1e-12 * step_max or abs(s) <= 1e-14:
                break
    return step, float(np.log1p(step * mu).sum())


def information_gradient(A: np.ndarray, F: np.ndarray, Linv: np.ndarray) -> np.ndarray:
    """``∇f_i = trace(M⁻¹ F_i) = <M⁻¹, F_i>`` (n,) from the flattened informations F (n, m²) and
    ``L⁻¹`` (``M = L Lᵀ``): one (n, m²) product, a sixth of the blocks' ``‖A_i L⁻ᵀ‖²`` (n r m²
    against n m², r = 6) (:func:`~optcal.planners.design.relaxation_certificate.relaxation_gradient`,
    which the certificate keeps). The two differ in the last bits only; the iterates take the same
    decisions from either (tested: the same weights bit for bit)."""
    return F @ (Linv.T @ Linv).reshape(-1)


def _fw_inner(
    A: np.ndarray, F0: np.ndarray, k: int, w: np.ndarray, tol: float, deadline: float, gradient: Gradient,
    max_iter: int = 20000,
) -> tuple[np.ndarray, float]:
    """Pairwise / away-step Frank-Wolfe on a working set A (n, r, m) from feasible w (n,).

    ``Σ w_i F_i`` is ``np.tensordot(w, F, 1)`` computed as tensordot does (one ``dot`` of the
    flattened F), without its argument handling, as are the steps' ``Σ d_i F_i``; ∇f by ``gradient``.
    """
    n, _, m = A.shape
    F = np.einsum("nri,nrj->nij", A, A).reshape(n, m * m)
    gap = np.inf
    for it in range(max_iter):
        Linv = inverse_factor(F0 + np.dot(w.reshape(1, n), F).reshape(m, m))  # (no log det: unused here)
        g = gradient(A, F, Linv)
        order = np.argsort(-g, kind="stable")
        s = np.zeros(n)
        s[order[:k]] = 1.0
        gap = float(g @ (s - w))
        if gap <= tol or (it % 64 == 0 and time.perf_counter() > deadline):
            break
        # Away vertex: the vertex of w's face (its 0s and 1s kept) with the least ∇f·v.
        v = (w >= 1.0).astype(float)
        frac = np.flatnonzero((w > 0.0) & (w < 1.0))
        need = k - int(v.sum())
        if need > 0 and frac.size:
            v[frac[np.argsort(g[frac], kind="stable")[:need]]] = 1.0
        best = (0.0, 0.0, None)
        pairwise = s - v
        for d, step_max in ((s - w, 1.0), (pairwise, _pairwise_max(w, pairwise))):
            slope = float(g @ d)  # φ'(0) = Σ μ
            if step_max <= 0 or slope <= 0:
                continue
            # φ is concave, φ(γ) <= γ φ'(0): a direction that cannot beat the best rise found is not
            # searched (its rise would not replace the best). The slack covers the rounding of Σ μ
            # against ∇f·d (each term's error is below 1e-15 of Σ |d_i| ∇f_i).
            if best[0] > 0 and step_max * (slope + 1e-10 * float(g @ np.abs(d))) < best[0]:
                continue
            nz = np.flatnonzero(d)
            Delta = np.dot(d[nz].reshape(1, nz.size), F[nz]).reshape(m, m)
            mu = np.linalg.eigvalsh(Linv @ Delta @ Linv.T)
            step, rise = _line_search(mu, step_max)
            if rise > best[0]:
                best = (rise, step, d)
        if best[2] is None:
            break
        w = w + best[1] * best[2]
        w[w < _SNAP] = 0.0
        w[w > 1.0 - _SNAP] = 1.0
    return w, gap


def _pairwise_max(w: np.ndarray, d: np.ndarray) -> float:
    up, down = d > 0, d < 0
    limits = np.concatenate([(1.0 - w[up]) / d[up], w[down] / -d[down]])
    return float(limits.min()) if limits.size else 0.0


def frank_wolfe(
    Aw: np.ndarray, F0w: np.ndarray, k: int, tol: float, deadline: float, gradient: Gradient = information_gradient
) -> tuple[np.ndarray, str]:
    """Frank-Wolfe with a working set: inner pairwise FW on few candidates, full-pool gradient outside.

    The optimum is mostly 0/1 with few fractional weights, so the inner problem
    runs on the candidates that can matter; each outer round evaluates ∇f on the
    full pool (chunked) and adds the candidates whose gradient would enter the
    top k. The returned w's certificate is always the full pool's. ``gradient(A, F, L⁻¹)``: ∇f on
    the working set (:func:`information_gradient`; the tests pass the blocks' own,
    ``lambda A, F, Linv: relaxation_gradient(A, Linv)``, and get the same weights).
    """
    N = Aw.shape[0]
    size = min(N, max(_WORKING_PER_POSE * k, 256))
    g = relaxation_gradient(Aw, np.eye(Aw.shape[2]))  # at the uniform design, M = I after whitening
    while True:
        work = np.sort(np.argsort(-g, kind="stable")[:size])
        ww = np.full(work.size, k / work.size)
        if np.linalg.eigvalsh(F0w + weighted_gram(Aw[work], ww))[0] > 1e-9 or size == N:
            break
        size = min(N, 2 * size)
    status = "max iterations"
    for _ in range(1000):
        ww, _ = _fw_inner(Aw[work], F0w, k, ww, 0.25 * tol, deadline, gradient)
        w = np.zeros(N)
        w[work] = ww
        _, gap, g = certificate(Aw, F0w, w, k)
        if gap <= tol:
            status = "converged"
            break
        if time.perf_counter() > deadline:
            status = "time limit"
            break
        threshold = np.partition(g[work], work.size - k)[work.size - k]  # k-th best inside
        outside = np.ones(N, dtype=bool)
        outside[work] = False
        new = np.flatnonzero(outside & (g > threshold))
        new = new[np.argsort(-g[new], kind="stable")[:size]]
        keep = (ww > 0) | (g[work] >= threshold)
        work, ww = np.concatenate([work[keep], new]), np.concatenate([ww[keep], np.zeros(new.size)])
        order = np.argsort(work)
        work, ww = work[order], ww[order]
    return w, status
