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
from typing import Any

import numpy as np

from optcal.errors import ArgumentError, SolverError
from optcal.files.json_document import JsonObject
from optcal.planners.design.design_arguments import as_blocks, as_int, as_prior
from optcal.planners.design.design_memo import Started, remembered
from optcal.planners.design.frank_wolfe_relaxation import frank_wolfe
from optcal.planners.design.relaxation_certificate import certificate, project_capped_simplex, weighted_gram
from optcal.planners.design.triangular_solve import lower_inverse

__all__ = ["Bound", "d_efficiency", "d_optimal_bound", "solved_by_frank_wolfe", "start_bound"]

METHODS = ("auto", "conic", "frank-wolfe")
# Statuses of cvxpy whose weights are used (the certificate makes any feasible w sound).
_USABLE = ("optimal", "optimal_inaccurate")
# Relative slack added to the certificate for floating-point rounding of log det and ∇f.
_ROUNDING = 1e-10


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

    def to_json(self) -> JsonObject:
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
        raise ArgumentError("bound", f"must be a Bound (from d_optimal_bound), got {type(bound).__name__}")
    if np.isnan(logdet_design):
        raise ArgumentError("logdet_design", "is nan")
    return float(np.exp((logdet_design - bound.logdet_upper) / m))


def solved_by_frank_wolfe(n_candidates: int, method: str = "auto", max_conic_candidates: int = 2000) -> bool:
    """Whether :func:`d_optimal_bound` of ``n_candidates`` solves by Frank-Wolfe (numpy alone) rather than by
    the conic solver (first): only such a bound may be computed in a forked worker, since Clarabel's thread
    pool (rayon) is not fork-safe (a child of a process that has solved a conic bound waits forever in it)."""
    return method == "frank-wolfe" or (method == "auto" and n_candidates > max_conic_candidates)


def start_bound(started: Started[Bound], name: str, blocks: np.ndarray, k: int, F0: np.ndarray | None = None,
                **options: object) -> None:
    """Start ``d_optimal_bound(blocks, k, F0=F0, **options)`` in ``started`` as ``name``: in a forked worker
    where it solves by Frank-Wolfe, here (when its value is asked for) where the conic solver may run
    (:func:`solved_by_frank_wolfe`, decided from the call's own ``method`` and ``max_conic_candidates``)."""
    choice: dict[str, Any] = {key: options[key] for key in ("method", "max_conic_candidates") if key in options}
    forkable = solved_by_frank_wolfe(len(blocks), **choice)
    started.add({name: (d_optimal_bound, (blocks, k), {"F0": F0, **options})}, in_process=not forkable)


@remembered  # a plan and its score share one bound (design_memo.py)
def d_optimal_bound(
    blocks: np.ndarray,
    k: int,
    F0: np.ndarray | None = None,
    method: str = "auto",
    solver: str = "CLARABEL",
    max_conic_candidates: int = 2000,
    time_limit_s: float | None = None,
    gap_tol: float = 1e-3,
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
    gap_tol: Frank-Wolfe stops at ``gap <= gap_tol · m``: D-efficiencies against the bound are within
    ``exp(-gap_tol)`` of those against the relaxation's optimum (1e-3: at most 0.1 % low; on the example
    pool 300 iterations, 0.15 s, 6e-4 above 1e-4's bound in log det: 0.004 %; certified at any tolerance).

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
        raise ArgumentError("method", f"must be one of {', '.join(METHODS)}; got {method!r}")
    max_conic_candidates = as_int(max_conic_candidates, "max_conic_candidates", 1)
    if time_limit_s is not None and not (np.isfinite(time_limit_s) and time_limit_s > 0):
        raise ArgumentError("time_limit_s", f"must be None or finite and > 0, got {time_limit_s!r}")
    if not (np.isfinite(gap_tol) and gap_tol > 0):
        raise ArgumentError("gap_tol", f"must be finite and > 0, got {gap_tol!r}")
    use_conic = not solved_by_frank_wolfe(N, method, max_conic_candidates)
    if use_conic:
        solver = _check_solver(solver)
    deadline = np.inf if time_limit_s is None else t0 + time_limit_s

    # Whiten by the uniform design M_ref = F0 + (k/N) Σ F_i: M_ref -> I, so both methods see a
    # well-conditioned problem (Clarabel fails on raw log-det designs of 2e3+ candidates).
    M_ref = F0 + (k / N) * weighted_gram(A, np.ones(N))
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
        w, status = frank_wolfe(Aw, F0w, k, gap_tol * m, deadline)
        kind, used = "Frank-Wolfe relaxation, duality-gap certificate", "numpy"
    f, gap, _ = certificate(Aw, F0w, w, k)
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


def _check_solver(solver: object) -> str:
    import cvxpy as cp  # lazily: the selection core does not need cvxpy

    if not isinstance(solver, str):
        raise ArgumentError("solver", f"must be a cvxpy solver name such as 'CLARABEL' or 'SCS', got {solver!r}")
    name = solver.upper()
    installed = cp.installed_solvers()
    if name not in installed:
        raise ArgumentError("solver", f"{solver!r} is not installed for cvxpy; installed: {', '.join(installed)}")
    return name


def _whitener(M_ref: np.ndarray, m: int) -> tuple[np.ndarray, float]:
    """T (m, m) with ``Tᵀ M_ref T = I`` (Jacobi-scaled Cholesky) and ``log det M_ref``."""
    d2 = np.diag(M_ref)
    undetermined = np.flatnonzero(d2 <= 0)
    if undetermined.size:
        raise ArgumentError(
            "blocks", f"and `F0` carry no information on parameter column(s) {undetermined.tolist()}: "
            "every design is singular"
        )
    d = np.sqrt(d2)
    Me = M_ref / np.outer(d, d)
    lam = np.linalg.eigvalsh(Me)
    if lam[0] < 1e-12:
        raise ArgumentError(
            "blocks", f"and `F0` together determine only {int((lam >= 1e-12).sum())} of {m} parameter "
            "directions: every design is singular"
        )
    L = np.linalg.cholesky(Me)
    T = lower_inverse(L).T / d[:, None]
    return T, 2.0 * float(np.log(np.diag(L)).sum() + np.log(d).sum())


# ---------------------------------------------------------------- conic


def _conic(
    Aw: np.ndarray, F0w: np.ndarray, k: int, solver: str, seconds_left: float
) -> tuple[np.ndarray, str]:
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
    wv = project_capped_simplex(np.asarray(w.value, dtype=float), k)
    if np.linalg.eigvalsh(F0w + weighted_gram(Aw, wv))[0] <= 0:
        # A degenerate vertex; mixing in the uniform design keeps w feasible and M(w) ≻ 0.
        wv = 0.999 * wv + 0.001 * k / N
    return wv, str(problem.status)
