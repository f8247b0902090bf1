"""A certified upper bound on log det M(S) over all k-pose designs, by convex relaxation.

The relaxation ``max f(w) = log det(F0 + Σ w_i F_i)`` s.t. ``Σ w = k``,
``0 <= w <= 1`` contains every design of k distinct poses (w = its indicator),
so its optimum bounds them all. The bound reported is a duality-gap
certificate valid for ANY weights w with ``M(w) ≻ 0``, however inaccurate the
solver that produced them: f is concave, so for every feasible w'
``f(w') <= f(w) + ∇f(w)·(w' - w)`` with ``∇f_i = trace(M(w)⁻¹ F_i)``, and the
largest right-hand side over the feasible set is
``f(w) + (sum of the k largest ∇f_i) - ∇f·w``. The gap term is Frank-Wolfe's.

Shapes as in :mod:`optcal.planners.design.design_criteria`: blocks (N, r, m), F0 (m, m); log
determinants in the units of M (noise-weighted SI, unscaled). Forced poses
are not a separate argument: fold them into F0 and reduce k.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from optcal.errors import ArgumentError, SolverError
from optcal.planners.design.design_arguments import as_blocks, as_int, as_prior
from optcal.planners.design.information_updates import chunks

__all__ = ["Bound", "d_efficiency", "d_optimal_bound"]

METHODS = ("auto", "conic", "frank-wolfe")
# Statuses of cvxpy whose weights are used (the certificate makes any feasible w sound).
_USABLE = ("optimal", "optimal_inaccurate")
# Relative slack added to the certificate for floating-point rounding of log det and ∇f.
_ROUNDING = 1e-10
# Weights this close to 0 or 1 are snapped there (keeps the face of w, hence away steps, exact).
_SNAP = 1e-12
# Frank-Wolfe's working set starts with this many candidates per pose of the design (and >= 256).
_WORKING_PER_POSE = 8


@dataclass(frozen=True, eq=False)
class Bound:
    """Certified upper bound on ``log det M(S)`` over every design S of k poses from the pool.

    logdet_upper: the bound, ``log det`` [log of 1/unit^(2m)], relaxed value + gap + rounding slack.
    kind: how it was obtained, e.g. "convex relaxation, duality-gap certificate (CLARABEL)".
    relaxed_logdet: ``f(w)`` at the returned weights (a lower bound on the relaxation's optimum).
    weights: (N,) relaxed weights in [0, 1] summing to k (read-only).
    gap: ``Σ top-k ∇f - ∇f·w >= 0``, so ``logdet_upper - relaxed_logdet`` up to the slack.
    status: solver status ("optimal", "optimal_inaccurate", "converged", "time limit", ...).
    solver: "CLARABEL", "SCS", ... for the conic method, "numpy" for Frank-Wolfe.
    seconds: wall time of the whole computation [s].
    """

    logdet_upper: float
    kind: str
    relaxed_logdet: float
    weights: np.ndarray
    gap: float
    status: str
    solver: str
    seconds: float

    def to_json(self) -> dict:
        return {
            "D_log_det_upper": self.logdet_upper,
            "kind": self.kind,
            "relaxed_log_det": self.relaxed_logdet,
            "gap": self.gap,
            "status": self.status,
            "solver": self.solver,
        }


def d_efficiency(logdet_design: float, bound: Bound, m: int) -> float:
    """D-efficiency ``exp((logdet_design - bound.logdet_upper) / m)`` in [0, 1] (m parameters)."""
    m = as_int(m, "m", 1)
    if not isinstance(bound, Bound):
        raise ArgumentError(f"`bound` must be a Bound (from d_optimal_bound), got {type(bound).__name__}")
    if np.isnan(logdet_design):
        raise ArgumentError("`logdet_design` is nan")
    return float(np.exp((logdet_design - bound.logdet_upper) / m))


def d_optimal_bound(
    blocks,
    k: int,
    F0=None,
    method: str = "auto",
    solver: str = "CLARABEL",
    max_conic_candidates: int = 2000,
    time_limit_s: float | None = None,
    gap_tol: float = 1e-4,
) -> Bound:
    """Solve the D-optimal relaxation and certify an upper bound on log det of any k-pose design.

    blocks: (N, r, m) candidate blocks; k: design size (1..N); F0: (m, m) prior
    information or None. method: "conic" (cvxpy ``log_det`` with ``solver`` named,
    on whitened information matrices), "frank-wolfe" (first-order, chunked, for
    1e4-1e5+ candidates) or "auto" (conic up to ``max_conic_candidates``
    candidates, else Frank-Wolfe; a failed conic solve falls back to Frank-Wolfe
    and says so in ``status``). Both stop on iteration limits, so the same inputs give
    the same bound on any machine and load; time_limit_s (None: none) adds an
    explicit wall-time limit [s] (the bound stays certified when it stops early, only
    looser, and ``status`` says "time limit").
    gap_tol: Frank-Wolfe stops when ``gap <= gap_tol · m``, i.e. when the
    D-efficiencies computed against the bound are within a factor
    ``exp(gap_tol)`` of those against the relaxation's optimum.

    Raises ValueError on bad arguments or a pool that, even with F0, leaves a
    parameter undetermined (then every design is singular), and SolverError
    when the conic solver fails and method="conic".
    """
    t0 = time.perf_counter()
    A = as_blocks(blocks)
    N, r, m = A.shape
    k = as_int(k, "k", 1, N)
    F0 = as_prior(F0, m)
    if method not in METHODS:
        raise ArgumentError(f"`method` must be one of {', '.join(METHODS)}; got {method!r}")
    max_conic_candidates = as_int(max_conic_candidates, "max_conic_candidates", 1)
    if time_limit_s is not None and not (np.isfinite(time_limit_s) and time_limit_s > 0):
        raise ArgumentError(f"`time_limit_s` must be None or finite and > 0, got {time_limit_s!r}")
    if not (np.isfinite(gap_tol) and gap_tol > 0):
        raise ArgumentError(f"`gap_tol` must be finite and > 0, got {gap_tol!r}")
    use_conic = method == "conic" or (method == "auto" and N <= max_conic_candidates)
    if use_conic:
        solver = _check_solver(solver)
    deadline = np.inf if time_limit_s is None else t0 + time_limit_s

    # Whiten by the uniform design M_ref = F0 + (k/N) Σ F_i: M_ref -> I, so both methods see a
    # well-conditioned problem (Clarabel fails on raw log-det designs of 2e3+ candidates).
    M_ref = F0 + (k / N) * _weighted_gram(A, np.ones(N))
    T, logdet_ref = _whitener(M_ref, m)
    Aw = (A.reshape(-1, m) @ T).reshape(N, r, m)
    F0w = T.T @ F0 @ T

    note = ""
    if use_conic:
        try:
            w, status = _conic(Aw, F0w, k, solver, deadline - time.perf_counter())
            kind, used = f"convex relaxation, duality-gap certificate ({solver})", solver
        except SolverError as err:
            if method == "conic":
                raise
            note = f"conic failed ({err}); "
            use_conic = False
    if not use_conic:
        w, status = _frank_wolfe(Aw, F0w, k, gap_tol * m, deadline)
        kind, used = "Frank-Wolfe relaxation, duality-gap certificate", "numpy"
    f, gap, _ = _certificate(Aw, F0w, w, k)
    slack = _ROUNDING * (abs(f) + abs(logdet_ref) + m + gap)
    w = w.copy()
    w.flags.writeable = False
    return Bound(
        logdet_upper=float(f + gap + logdet_ref + slack),
        kind=kind,
        relaxed_logdet=float(f + logdet_ref),
        weights=w,
        gap=float(gap),
        status=note + status,
        solver=used,
        seconds=time.perf_counter() - t0,
    )


def _check_solver(solver) -> str:
    import cvxpy as cp  # lazily: the selection core does not need cvxpy

    if not isinstance(solver, str):
        raise ArgumentError(f"`solver` must be a cvxpy solver name such as 'CLARABEL' or 'SCS', got {solver!r}")
    name = solver.upper()
    installed = cp.installed_solvers()
    if name not in installed:
        raise ArgumentError(f"`solver` {solver!r} is not installed for cvxpy; installed: {', '.join(installed)}")
    return name


def _whitener(M_ref: np.ndarray, m: int) -> tuple[np.ndarray, float]:
    """T (m, m) with ``Tᵀ M_ref T = I`` (Jacobi-scaled Cholesky) and ``log det M_ref``."""
    d2 = np.diag(M_ref)
    undetermined = np.flatnonzero(d2 <= 0)
    if undetermined.size:
        raise ArgumentError(
            f"`blocks` and `F0` carry no information on parameter column(s) {undetermined.tolist()}: "
            "every design is singular"
        )
    d = np.sqrt(d2)
    Me = M_ref / np.outer(d, d)
    lam = np.linalg.eigvalsh(Me)
    if lam[0] < 1e-12:
        raise ArgumentError(
            f"`blocks` and `F0` together determine only {int((lam >= 1e-12).sum())} of {m} parameter "
            "directions: every design is singular"
        )
    L = np.linalg.cholesky(Me)
    T = solve_triangular(L, np.eye(m), lower=True).T / d[:, None]
    return T, 2.0 * float(np.log(np.diag(L)).sum() + np.log(d).sum())


def _weighted_gram(A: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``Σ w_i A_iᵀ A_i`` (m, m), chunked over candidates."""
    _, r, m = A.shape
    out = np.zeros((m, m))
    nz = np.flatnonzero(w)
    for sl in chunks(nz.size, 2 * r * m):
        idx = nz[sl]
        flat = A[idx].reshape(-1, m)
        out += flat.T @ (flat * np.repeat(w[idx], r)[:, None])
    return 0.5 * (out + out.T)


def _gradient(A: np.ndarray, Linv: np.ndarray) -> np.ndarray:
    """``∇f_i = trace(M⁻¹ F_i) = ‖A_i L⁻ᵀ‖²`` (N,) with ``M = L Lᵀ``, chunked."""
    N, r, m = A.shape
    g = np.empty(N)
    for sl in chunks(N, 2 * r * m):
        W = A[sl].reshape(-1, m) @ Linv.T
        g[sl] = np.einsum("ij,ij->i", W, W).reshape(-1, r).sum(axis=1)
    return g


def _factor(M: np.ndarray) -> tuple[np.ndarray, float]:
    """``L⁻¹`` and ``log det M`` for a PD M (whitened, so plain Cholesky is well conditioned)."""
    try:
        L = np.linalg.cholesky(M)
    except np.linalg.LinAlgError as err:
        raise SolverError("relaxed information matrix M(w) is not positive definite") from err
    return solve_triangular(L, np.eye(len(M)), lower=True), 2.0 * float(np.log(np.diag(L)).sum())


def _top_k_sum(g: np.ndarray, k: int) -> float:
    return float(np.partition(g, g.size - k)[g.size - k :].sum())


def _certificate(A, F0, w, k) -> tuple[float, float, np.ndarray]:
    """``f(w)``, the gap ``Σ top-k ∇f - ∇f·w`` (>= 0 when w is feasible) and ∇f (N,)."""
    Linv, f = _factor(F0 + _weighted_gram(A, w))
    g = _gradient(A, Linv)
    return f, max(0.0, _top_k_sum(g, k) - float(g @ w)), g


def _project_capped_simplex(v: np.ndarray, k: int) -> np.ndarray:
    """Euclidean projection of v onto ``{0 <= w <= 1, Σ w = k}`` (bisection on the shift)."""
    lo, hi = float(v.min()) - 1.0, float(v.max())
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.clip(v - mid, 0.0, 1.0).sum() > k:
            lo = mid
        else:
            hi = mid
    w = np.clip(v - 0.5 * (lo + hi), 0.0, 1.0)
    return w * (k / w.sum())  # a relative 1e-15 fix-up of the sum; the certificate needs no exactness


# ---------------------------------------------------------------- conic


def _conic(Aw, F0w, k, solver, seconds_left) -> tuple[np.ndarray, str]:
    import cvxpy as cp

    N, _, m = Aw.shape
    F = np.einsum("nri,nrj->ijn", Aw, Aw).reshape(m * m, N)
    w = cp.Variable(N)
    M = cp.reshape(F @ w, (m, m), order="C") + F0w
    problem = cp.Problem(cp.Maximize(cp.log_det(M)), [cp.sum(w) == k, w >= 0, w <= 1])
    timed = np.isfinite(seconds_left)  # a wall-clock limit only when the caller asked for one
    limit = max(1.0, seconds_left) if timed else None
    options = {
        # cvxpy lifts log det into a PSD cone on [[M, Z], [Zᵀ, diag Z]] with Z triangular; Clarabel's
        # default chordal decomposition splits that sparsity pattern into ~11 overlapping cones and
        # stalls ("InsufficientProgress") on some pools of a few hundred candidates. M(w) is dense,
        # so the decomposition buys nothing: solve the one PSD cone as it is.
        "CLARABEL": {"chordal_decomposition_enable": False, **({"time_limit": limit} if timed else {})},
        "SCS": {"eps": 1e-7, "max_iters": 100_000, **({"time_limit_secs": limit} if timed else {})},
    }
    try:
        problem.solve(solver=solver, **options.get(solver, {}))
    except cp.error.SolverError as err:
        raise SolverError(f"{solver} failed on the D-optimal relaxation: {err}") from err
    if problem.status not in _USABLE or w.value is None:
        raise SolverError(f"{solver} returned status {problem.status!r} on the D-optimal relaxation")
    wv = _project_capped_simplex(np.asarray(w.value, dtype=float), k)
    if np.linalg.eigvalsh(F0w + _weighted_gram(Aw, wv))[0] <= 0:
        # A degenerate vertex; mixing in the uniform design keeps w feasible and M(w) ≻ 0.
        wv = 0.999 * wv + 0.001 * k / N
    return wv, str(problem.status)


# ---------------------------------------------------------------- Frank-Wolfe


def _line_search(mu: np.ndarray, step_max: float) -> tuple[float, float]:
    """Maximise ``φ(γ) = Σ log(1 + γ μ)`` on [0, step_max]; returns (γ, φ(γ)). φ'(0) > 0 assumed."""

    def slope(x):
        den = 1.0 + x * mu
        return -np.inf if (den <= 0).any() else float((mu / den).sum())

    if slope(step_max) >= 0:
        step = step_max
    else:
        lo, hi = 0.0, step_max
        step = 0.5 * step_max
        for _ in range(100):
            s = slope(step)
            if s > 0:
                lo = step
            else:
                hi = step
            den = 1.0 + step * mu
            curv = float((mu**2 / den**2).sum())
            newton = step + s / curv if np.isfinite(s) and curv > 0 else -1.0
            step = newton if lo < newton < hi else 0.5 * (lo + hi)
            if hi - lo <= 1e-12 * step_max or abs(s) <= 1e-14:
                break
    return step, float(np.log1p(step * mu).sum())


def _fw_inner(A, F0, k, w, tol, deadline, max_iter=20000) -> tuple[np.ndarray, float]:
    """Pairwise / away-step Frank-Wolfe on a working set A (n, r, m) from feasible w (n,)."""
    n, r, m = A.shape
    F = np.einsum("nri,nrj->nij", A, A)
    gap = np.inf
    for it in range(max_iter):
        Linv, _ = _factor(F0 + np.tensordot(w, F, 1))
        Z = A.reshape(-1, m) @ Linv.T
        g = np.einsum("ij,ij->i", Z, Z).reshape(n, r).sum(axis=1)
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
        for d, step_max in ((s - w, 1.0), (s - v, _pairwise_max(w, s - v))):
            if step_max <= 0 or float(g @ d) <= 0:
                continue
            nz = np.flatnonzero(d)
            Delta = np.tensordot(d[nz], F[nz], 1)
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


def _frank_wolfe(Aw, F0w, k, tol, deadline) -> tuple[np.ndarray, str]:
    """Frank-Wolfe with a working set: inner pairwise FW on few candidates, full-pool gradient outside.

    The optimum is mostly 0/1 with few fractional weights, so the inner problem
    runs on the candidates that can matter; each outer round evaluates ∇f on the
    full pool (chunked) and adds the candidates whose gradient would enter the
    top k. The returned w's certificate is always the full pool's.
    """
    N = Aw.shape[0]
    size = min(N, max(_WORKING_PER_POSE * k, 256))
    g = _gradient(Aw, np.eye(Aw.shape[2]))  # at the uniform design, M = I after whitening
    while True:
        work = np.sort(np.argsort(-g, kind="stable")[:size])
        ww = np.full(work.size, k / work.size)
        if np.linalg.eigvalsh(F0w + _weighted_gram(Aw[work], ww))[0] > 1e-9 or size == N:
            break
        size = min(N, 2 * size)
    status = "max iterations"
    for _ in range(1000):
        ww, _ = _fw_inner(Aw[work], F0w, k, ww, 0.25 * tol, deadline)
        w = np.zeros(N)
        w[work] = ww
        _, gap, g = _certificate(Aw, F0w, w, k)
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
