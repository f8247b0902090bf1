"""From a solved parameter vector to a :class:`CalibrationResult`: covariance, stds, checks.

Linearised at the estimate, the covariance of the estimated parameters is
``(J^T J)^-1`` of the noise-weighted Jacobian with prior rows (the
Cramér-Rao bound for Gaussian noise). With ``std_from="residuals"`` it is
scaled by ``chi2 / dof``. The result's ``std_kind`` says which: ``"cramer_rao"``,
``"residual_scaled"`` or, with a robust loss (IRLS-weighted rows), ``"robust"``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from optcal.errors import ArgumentError, SolverError
from optcal.files.units import m_to_mm, rad_to_deg
from optcal.identification.identifiability import Identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.stacked_qr import is_large, pose_chunks, stacked_r
from optcal.results.calibration_result import NOMINAL_START, CalibrationResult
from optcal.results.outliers import (
    OutlierReport,
    loss_weights,
    outlier_report,
    studentised_outliers,
    studentised_statistic,
)
from optcal.results.residual_stats import residual_stats
from optcal.results.solver_report import SolverReport
from optcal.solvers.evaluations import Evaluations

__all__ = ["STD_FROM", "finish_result"]

STD_FROM = ("model", "residuals")
CONVERGED_STEP = 1e-3


def finish_result(
    problem: IdentificationProblem,
    ident: Identifiability,
    x: np.ndarray,
    x0: np.ndarray,
    method: str,
    status: int,
    message: str,
    n_evaluations: int,
    n_jacobians: int,
    iterations: int | None = None,
    std_from: str = "model",
    start: str | None = None,
    converged: bool | None = None,
    loss: str = "linear",
    stacked: bool | None = None,
    r_factor: np.ndarray | None = None,
    evaluations: Evaluations | None = None,
) -> CalibrationResult:
    """Covariance, stds, noise estimate and the convergence check at estimate ``x``.

    ``converged`` overrides the default check (status > 0 and a final joint
    Gauss-Newton step below 1e-3 std) for solvers that do not solve the joint problem.
    With a robust ``loss`` the rows are weighted by the loss's IRLS weights at
    the solution (a gross outlier then carries almost no information).

    ``stacked`` (default: above :data:`~optcal.identification.stacked_qr.DENSE_MAX_ROWS` data rows)
    takes the same quantities from the R factor of ``[J r]`` accumulated over pose
    chunks (``r_factor``, when the solver has it at ``x``), never the whole Jacobian. ``evaluations``:
    the solver's :class:`~optcal.solvers.evaluations.Evaluations` (its points reused), else a fresh one.
    """
    if std_from not in STD_FROM:
        raise ArgumentError("std_from", f"must be one of {', '.join(STD_FROM)}, got '{std_from}'")
    est = np.flatnonzero(ident.estimated)
    m_data = problem.n_data_rows
    m_seen = problem.n_observed_rows  # the zero rows of missing markers carry nothing
    dof = max(m_seen + len(problem.prior_index) - len(est), 1)
    stacked = is_large(problem) if stacked is None else stacked
    ev = Evaluations.of(problem, evaluations)
    lin = _linearised(ev, x, est, loss, stacked, r_factor, method)
    s, Vt = lin.s, lin.Vt
    C_est = (Vt.T / s**2) @ Vt
    chi2 = lin.rr / dof
    # unweighted residuals (noise units): a down-weighted outlier must still stand out
    if stacked or lin.J is None or lin.r_raw is None:  # the stacked path keeps no dense rows
        outliers = _chunked_outliers(problem, x, ev.errors(x), est, C_est, loss, ev.chunk_jacobians(x, est))
    else:
        outliers = studentised_outliers(lin.J[:m_data], lin.r_raw[:m_data], C_est, problem.rows_per_pose)
    if std_from == "residuals":
        C_est = C_est * chi2
    step = -(Vt.T @ (lin.Utr / s))
    std_est = np.sqrt(np.diag(C_est))
    final_step = float(np.max(np.abs(step) / std_est)) if est.size else 0.0
    cov, std = _full_covariance(problem.n_parameters, est, C_est, std_est, ident)
    noise_pos, noise_ori = _residual_noise(problem, ev.errors(x), len(est))
    ok = status > 0 and final_step < CONVERGED_STEP if converged is None else converged
    optimality = float(np.max(np.abs(lin.grad))) if lin.grad.size else 0.0
    report = SolverReport(
        method, bool(ok and np.all(np.isfinite(x))), int(status), message, int(n_evaluations),
        int(n_jacobians), final_step, optimality, iterations,
    )
    return CalibrationResult(
        problem=problem,
        identifiability=ident,
        x=np.asarray(x, dtype=float).copy(),
        std=std,
        covariance=cov,
        solver=report,
        before=residual_stats(problem, x0, ev.errors(x0)),
        after=residual_stats(problem, x, ev.errors(x)),
        noise_position_mm=noise_pos,
        noise_orientation_deg=noise_ori,
        chi2_per_dof=chi2,
        std_from=std_from,
        x0=np.asarray(x0, dtype=float).copy(),
        outliers=outliers,
        loss=loss,
        start=NOMINAL_START if start is None else start,
        std_kind=_std_kind(loss, std_from),
    )


def _std_kind(loss: str, std_from: str) -> str:
    """What the stds are (a key of :data:`~optcal.results.calibration_result.STD_KINDS`)."""
    if loss != "linear":
        return "robust"
    return "residual_scaled" if std_from == "residuals" else "cramer_rao"


def _full_covariance(
    n: int, est: np.ndarray, C_est: np.ndarray, std_est: np.ndarray, ident: Identifiability
) -> tuple[np.ndarray, np.ndarray]:
    """``(covariance (n, n), std (n,))`` over the whole registry: NaN where not estimated (and for
    a start value the data do not move), 0 where fixed."""
    cov = np.full((n, n), np.nan)
    cov[np.ix_(est, est)] = C_est
    std = np.full(n, np.nan)
    std[est] = std_est
    std[[i for i, d in enumerate(ident.determined_by) if d == "initial guess"]] = np.nan
    std[[i for i, d in enumerate(ident.determined_by) if d == "fixed"]] = 0.0
    return cov, std


class _Linearised(NamedTuple):
    """The weighted regression of the estimated parameters at the estimate, by its SVD ``J = U S V^T``.

    ``s`` (k,), ``Vt`` (k, k); ``Utr``: ``U^T r``; ``rr``: ``|r|^2``; ``grad``: ``J^T r``;
    ``J`` and ``r_raw`` (the unweighted residual): the dense rows, None on the stacked path.
    """

    s: np.ndarray
    Vt: np.ndarray
    Utr: np.ndarray
    rr: float
    grad: np.ndarray
    J: np.ndarray | None
    r_raw: np.ndarray | None


def _linearised(
    ev: Evaluations,
    x: np.ndarray,
    est: np.ndarray,
    loss: str,
    stacked: bool,
    r_factor: np.ndarray | None,
    method: str,
) -> _Linearised:
    """The SVD of the weighted Jacobian on ``est`` at ``x``: dense, or from the stacked R factor
    (``J = Q R_J``, ``Q^T r = c``: the SVD of ``R_J`` is that of ``J``, ``U = Q U_R``).
    :class:`~optcal.errors.SolverError` where it is singular."""
    problem = ev.problem
    if stacked:
        R = stacked_r(problem, x, est, loss) if r_factor is None else r_factor
        U_R, s, Vt = np.linalg.svd(R[:-1, :-1])
        grad = R[:-1, :-1].T @ R[:-1, -1]
        lin = _Linearised(s, Vt, U_R.T @ R[:-1, -1], float(R[:, -1] @ R[:, -1]), grad, None, None)
    else:
        m_data = problem.n_data_rows
        r_raw = ev.residual(x)
        w = np.ones_like(r_raw)
        w[:m_data] = loss_weights(r_raw[:m_data], loss)
        J = ev.jacobian(x, est) * w[:, None]
        r = r_raw * w
        U, s, Vt = np.linalg.svd(J, full_matrices=False)
        lin = _Linearised(s, Vt, U.T @ r, float(r @ r), J.T @ r, J, r_raw)
    if s.size == 0:
        raise SolverError(f"{method}: nothing to estimate: every parameter is fixed (a prior std of 0) or held by convention")
    if s[-1] <= 1e-12 * s[0]:
        raise SolverError(
            f"{method}: the Jacobian of the estimated parameters is singular at the solution "
            "(condition > 1e12); the poses do not determine them — add poses or priors"
        )
    return lin


def _residual_noise(
    problem: IdentificationProblem, errors: tuple[np.ndarray, np.ndarray], n_estimated: int
) -> tuple[float, float | None]:
    """Noise seen in the pose ``errors`` at the estimate: position [mm] and orientation [deg] (None:
    position-only), corrected for the degrees of freedom the fit used."""
    m_seen = problem.n_observed_rows
    e_pos, e_ori = errors
    frac = max(m_seen - n_estimated, 1) / m_seen
    n_pos = 3 * int(problem.marker_seen.sum())
    noise_pos = float(m_to_mm(np.sqrt(np.sum(e_pos**2) / n_pos / frac)))
    noise_ori = float(rad_to_deg(np.sqrt(np.mean(e_ori**2) / frac))) if problem.use_orientation else None
    return noise_pos, noise_ori


def _chunked_outliers(
    problem: IdentificationProblem,
    x: np.ndarray,
    errors: tuple[np.ndarray, np.ndarray],
    est: np.ndarray,
    C_est: np.ndarray,
    loss: str,
    jacobians: list[np.ndarray] | None = None,
) -> OutlierReport:
    """:func:`~optcal.results.outliers.studentised_outliers` of all poses, one pose chunk at a time
    (``errors``: the pose errors at ``x``; ``jacobians``: each chunk's data Jacobian on ``est`` at
    ``x`` where the solve kept them, else computed)."""
    t = []
    (e_pos, e_ori), a = errors, 0
    chunks = list(pose_chunks(problem))
    if jacobians is not None and [J.shape[0] for J in jacobians] != [part.n_data_rows for part in chunks]:
        jacobians = None  # chunked otherwise: computed here
    for k, part in enumerate(chunks):
        b = a + part.n_poses
        r_raw = part.weighted_errors((e_pos[a:b], e_ori[a:b]))
        a = b
        J_est = part.data_jacobian(x)[:, est] if jacobians is None else jacobians[k]
        J = J_est * loss_weights(r_raw, loss)[:, None]
        t.append(studentised_statistic(J, r_raw, C_est, problem.rows_per_pose))
    return outlier_report(np.concatenate(t), problem.rows_per_pose)
