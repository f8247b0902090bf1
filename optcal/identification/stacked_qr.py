"""The R factor of the stacked regression ``[J r]``, accumulated over pose chunks.

For the weighted Jacobian ``J`` (m x k, m = N · rows_per_pose + priors) of
some parameter columns and the weighted residual ``r`` (m,), the upper
triangular R factor of ``[J r]`` ((k + 1) x (k + 1)) holds everything least
squares needs:

    R = [[R_J, c], [0, rho]],   J = Q R_J,   Q^T r = c,   |r|^2 = |c|^2 + rho^2

so ``J^T J = R_J^T R_J``, the singular values and right singular vectors of
``J`` are those of ``R_J``, and ``J^T r = R_J^T c``. It is built chunk by
chunk, ``R <- R factor of [R; J_chunk r_chunk]``, so a large data set's
Jacobian (10^6 poses: 6·10^6 x 16) is never in memory; only one chunk of
:data:`CHUNK_POSES` poses is. Orthogonal updates: as accurate as a QR of the
whole matrix (no squared condition number, unlike summing ``J^T J``).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator

import numpy as np
import numpy.typing as npt

from optcal.identification.identification_problem import IdentificationProblem
from optcal.results.outliers import loss_weights

__all__ = ["CHUNK_POSES", "DENSE_MAX_ROWS", "is_large", "pose_chunks", "r_factor", "stacked_r"]

CHUNK_POSES = 20_000  # poses per chunk: 20000 x 6 rows x 19 columns x 8 B = 18 MB per block
# Above this many data rows (10000 full poses) the lm solver, its covariance and the
# identifiability analysis work on the stacked R factor instead of the dense Jacobian
# (which at 10^6 poses would take 0.9 GB, and MINPACK copies it).
DENSE_MAX_ROWS = 60_000


def is_large(problem: IdentificationProblem) -> bool:
    """Whether ``problem`` has more than :data:`DENSE_MAX_ROWS` data rows (the stacked path)."""
    return problem.n_data_rows > DENSE_MAX_ROWS


def pose_chunks(
    problem: IdentificationProblem, chunk_poses: int | None = None
) -> Iterator[IdentificationProblem]:
    """The problem restricted to consecutive blocks of ``chunk_poses`` (default
    :data:`CHUNK_POSES`) poses (views, no copies)."""
    chunk_poses = CHUNK_POSES if chunk_poses is None else chunk_poses
    for a in range(0, problem.n_poses, chunk_poses):
        yield problem.pose_block(a, a + chunk_poses)


# entries of a block up to which numpy's qr factors it (its two copies cheaper than dgeqrf's call), and up
# to which it does while scipy.linalg is not imported (the copies cheaper than importing it)
_NUMPY_QR_MAX = 200_000
_NUMPY_QR_UNIMPORTED = 20_000_000


def r_factor(A: np.ndarray, overwrite: bool = False) -> np.ndarray:
    """The R factor of ``A`` (same column-subset ranks and singular values, fewer rows);
    ``A`` itself when it has no more rows than columns.

    LAPACK's ``dgeqrf`` with its optimal workspace, as ``numpy.linalg.qr(A, mode="r")`` calls it
    (the same numbers), without numpy's two copies of ``A``; ``overwrite``: a Fortran-ordered
    ``A`` is factored in place (its contents are lost). Blocks of up to :data:`_NUMPY_QR_MAX`
    entries, and up to :data:`_NUMPY_QR_UNIMPORTED` while nothing has imported ``scipy.linalg``
    (a plan's pool, a score's poses), are factored by numpy's qr itself: importing
    ``scipy.linalg`` costs 0.3-0.5 s, numpy's copies of a million entries a few ms."""
    if A.shape[0] <= A.shape[1]:
        return A
    if A.size <= _NUMPY_QR_MAX or (A.size <= _NUMPY_QR_UNIMPORTED and "scipy.linalg" not in sys.modules):
        return np.asarray(np.linalg.qr(A, mode="r"))  # mode "r": R alone (the same array, no copy)
    from scipy.linalg import lapack  # numpy's qr copies a 10^5-row block twice: a third of its time

    m, n = A.shape
    work = lapack.dgeqrf_lwork(m, n)[0]
    a = A if overwrite and A.flags.f_contiguous and A.dtype == np.float64 else np.array(A, dtype=float, order="F")
    qr, _, _, info = lapack.dgeqrf(a, lwork=int(work), overwrite_a=True)
    if info < 0:
        raise np.linalg.LinAlgError(f"QR factorization: argument {-info} of dgeqrf is illegal")
    return np.ascontiguousarray(np.triu(qr[:n]))  # numpy's R is C-ordered (products downstream see the same layout)


def stacked_r(
    problem: IdentificationProblem,
    x: npt.ArrayLike,
    columns: npt.ArrayLike | None = None,
    loss: str = "linear",
    with_priors: bool = True,
    with_residual: bool = True,
    chunk_poses: int | None = None,
    errors: list[tuple[np.ndarray, np.ndarray]] | None = None,
    jacobians: list[np.ndarray] | None = None,
) -> np.ndarray:
    """The R factor of ``[J r]`` (or of ``J`` alone) at parameters ``x``.

    Args:
        x: (n,) parameters [SI].
        columns: indices of the Jacobian's columns (default: all n parameters).
        loss: rows weighted by :func:`~optcal.results.outliers.loss_weights` of the data residuals
            (``"linear"``: unweighted), as the robust IRLS solve weights them.
        with_priors: append the prior rows (never loss-weighted).
        with_residual: append the residual column (``(k + 1) x (k + 1)``; else ``k x k``).
        chunk_poses: poses per chunk (default :data:`CHUNK_POSES`).
        errors: a list to which each chunk's pose errors at ``x`` are appended (as
            :meth:`~optcal.identification.identification_problem.IdentificationProblem.pose_errors`
            gives them; without the residual too, from the same pass as the Jacobian).
        jacobians: a list to which each chunk's data Jacobian on ``columns`` is appended (as
            ``data_jacobian(x)[:, columns]`` gives it, before any loss weights; held, not copied).

    Returns:
        (k + 1, k + 1) upper triangular (rows beyond the data are zero-padded
        when there are fewer rows than columns), k = ``len(columns)``.
    """
    x = np.asarray(x, dtype=float)
    cols = np.arange(problem.n_parameters) if columns is None else np.asarray(columns, dtype=int)
    all_columns = np.array_equal(cols, np.arange(problem.n_parameters))
    k = cols.size
    width = k + int(with_residual)
    R = np.zeros((0, width))
    for part in pose_chunks(problem, chunk_poses):
        m = part.n_data_rows
        # [R; J r] in one array, in LAPACK's column order (no stacking copies)
        block = np.empty((R.shape[0] + m, width), order="F")
        block[: R.shape[0]] = R
        if with_residual or loss != "linear" or errors is not None:
            e, J_blocks = part.errors_and_jacobians(x)  # one pass of the kinematics for both
            J = J_blocks.reshape(m, problem.n_parameters)
            r = part.weighted_errors(e)
            if errors is not None:
                errors.append(e)
            w = loss_weights(r, loss)
            J = J if all_columns else J[:, cols]
            block[R.shape[0] :, :k] = J * w[:, None] if loss != "linear" else J
            if with_residual:
                block[R.shape[0] :, k] = r * w
        else:
            J = part.data_jacobian(x)
            J = J if all_columns else J[:, cols]
            block[R.shape[0] :, :k] = J
        if jacobians is not None:
            jacobians.append(J)
        R = r_factor(block, overwrite=True)
    if with_priors and problem.prior_index.size:
        P = problem.prior_jacobian()[:, cols]
        block = np.column_stack([P, problem.prior_residual(x)]) if with_residual else P
        R = r_factor(np.vstack([R, block]))
    if R.shape[0] < width:
        R = np.vstack([R, np.zeros((width - R.shape[0], width))])
    return R
