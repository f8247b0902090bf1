"""Optimal-design criteria of k measurement poses chosen from N candidates, and their information.

Pure linear algebra on noise-weighted Jacobian blocks. Candidate ``i``
contributes a block ``A_i`` (r, m) (r = 6 rows for full-pose data, 3 for
position-only; m determined parameters) and the information ``F_i = A_iᵀ A_i``.
A prior adds a fixed PSD ``F0`` (m, m). A design S (distinct indices) has the
information ``M(S) = F0 + Σ_{i∈S} F_i``, in the units of the blocks (SI,
noise-weighted: ``[1] / [unit of the parameter]²`` entrywise).

Every criterion is oriented so that LARGER IS BETTER (:func:`criterion_value`):

- ``"D"``: ``log det M``;
- ``"A"``: ``-trace(M⁻¹)``;
- ``"E"``: ``λ_min(M)``;
- ``"O1"``: ``log O1`` with ``O1 = (s1…sm)^(1/m) / √N`` (Borm-Menq);
- ``"O2"``: ``s_min / s_max``; ``"O3"``: ``s_min``; ``"O4"``: ``s_min² / s_max``;
- ``"G"``: ``-max_t`` (``g_mode="max"``) or ``-mean_t`` (``"mean"``) of the predicted
  variance ``trace(B_t M⁻¹ B_tᵀ)`` at test poses with blocks ``B_t`` (T, r', m).

``s`` are the singular values of the stacked (scaled) Jacobian, i.e. the square
roots of the eigenvalues of ``M``, never the eigenvalues themselves. A column
scaling ``scale`` (m,) divides the blocks' columns (``A_i / s``), so every
criterion is evaluated on ``M_s = M / (s sᵀ)``; ``scale=None`` is no scaling (the
scale-free indices of DOMAIN.md use ``s`` = the column norms of the stacked
Jacobian). G does not depend on the scaling.

A numerically singular ``M`` (smallest eigenvalue of its unit-diagonal Jacobi
scaling below 1e-12, i.e. cond(J) beyond ~1e6 after column equilibration, or a
parameter nothing informs) scores ``-inf`` on every criterion.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.identification.design_information import information_matrix as core_information_matrix
from optcal.planners.design.design_arguments import (
    as_blocks,
    as_indices,
    as_int,
    as_prior,
    as_scale,
    check_criterion,
)
from optcal.planners.design.triangular_solve import lower_inverse

__all__ = [
    "criterion_value",
    "design_value",
    "gram",
    "information_matrix",
    "inverse_factor",
]

# Smallest eigenvalue of the Jacobi-scaled (unit-diagonal) M below which M counts as singular.
_SINGULAR_EIG = 1e-12


def inverse_factor(M: np.ndarray, check: bool = True) -> tuple[np.ndarray, float] | None:
    """``K`` (m, m) with ``M⁻¹ = K Kᵀ`` and ``log det M``, by Jacobi-scaled Cholesky; None if singular.

    The Jacobi scaling (unit diagonal) makes the singularity test unit-free (columns in m
    and rad); ``check=False`` only requires the Cholesky factor to exist (ridge-regularised M).
    """
    d2 = np.diag(M)
    if not (d2 > 0).all():
        return None
    d = np.sqrt(d2)
    Me = M / np.outer(d, d)
    if check and np.linalg.eigvalsh(Me)[0] < _SINGULAR_EIG:
        return None
    try:
        L = np.linalg.cholesky(Me)
    except np.linalg.LinAlgError:
        return None
    K = lower_inverse(L).T / d[:, None]
    return K, 2.0 * float(np.log(np.diag(L)).sum() + np.log(d).sum())


def design_value(
    M: np.ndarray,
    criterion: str,
    n_poses: int,
    scale: np.ndarray | None,
    test_blocks: np.ndarray | None,
    g_mode: str,
) -> float:
    """Criterion of M (inputs already validated); larger is better, -inf when singular."""
    factor = inverse_factor(M)
    if factor is None:
        return -np.inf
    K, logdet = factor
    m = len(M)
    if criterion in ("D", "O1"):
        if scale is not None:
            logdet -= 2.0 * float(np.log(scale).sum())
        if criterion == "D":
            return logdet
        return 0.5 * logdet / m - 0.5 * float(np.log(n_poses))
    if criterion == "A":
        var = np.einsum("ij,ij->i", K, K)  # diag(M⁻¹)
        return -float(var @ (scale**2)) if scale is not None else -float(var.sum())
    if criterion == "G":
        if test_blocks is None:
            raise ArgumentError("test_blocks", "(T, r, m) is required for criterion 'G'")
        Y = test_blocks.reshape(-1, m) @ K
        var = np.einsum("ij,ij->i", Y, Y).reshape(len(test_blocks), -1).sum(axis=1)
        return -float(var.max() if g_mode == "max" else var.mean())
    Ms = M if scale is None else M / np.outer(scale, scale)
    lam = np.linalg.eigvalsh(Ms)
    if lam[0] <= 0:
        return -np.inf
    if criterion == "E":
        return float(lam[0])
    sv_min, sv_max = np.sqrt(lam[0]), np.sqrt(lam[-1])
    return float({"O2": sv_min / sv_max, "O3": sv_min, "O4": sv_min**2 / sv_max}[criterion])


def criterion_value(
    M: npt.ArrayLike,
    criterion: str,
    n_poses: int,
    scale: npt.ArrayLike | None = None,
    test_blocks: np.ndarray | None = None,
    g_mode: str = "max",
) -> float:
    """Score of an information matrix; LARGER IS BETTER, ``-inf`` for a singular one.

    M: (m, m) information ``F0 + Σ F_i`` [1/unit²]. criterion: one of :data:`CRITERIA`
    (module docstring). n_poses: the N of O1's ``1/√N`` (poses in the design).
    scale: (m,) column scaling of the Jacobian (``A / scale``), None = none.
    test_blocks: (T, r', m) test-pose blocks, required for ``"G"``; g_mode: ``"max"``
    (worst test pose) or ``"mean"``. Returns ``log det`` for D, ``log O1`` for O1,
    ``-trace(M⁻¹)`` for A, ``-variance`` for G, the plain index for E, O2-O4.
    """
    try:
        Mv = np.asarray(M, dtype=float)
    except (TypeError, ValueError) as err:
        raise ArgumentError("M", "must be a numeric (m, m) array") from err
    if Mv.ndim != 2 or Mv.shape[0] != Mv.shape[1] or Mv.shape[0] < 1:
        raise ArgumentError("M", f"must be a square (m, m) matrix, got shape {Mv.shape}")
    if not np.isfinite(Mv).all():
        raise ArgumentError("M", "has non-finite entries")
    m = Mv.shape[0]
    n_poses = as_int(n_poses, "n_poses", 1)
    tb = check_criterion(criterion, test_blocks, g_mode, m)
    return design_value(0.5 * (Mv + Mv.T), criterion, n_poses, as_scale(scale, m), tb, g_mode)


def information_matrix(blocks: np.ndarray, selected: np.ndarray, F0: np.ndarray | None = None) -> np.ndarray:
    """``M(S) = F0 + Σ_{i∈S} A_iᵀ A_i`` (m, m) for blocks (N, r, m) and indices ``selected`` (k,):
    the arguments checked, then the core's one information matrix
    (:func:`optcal.identification.design_information.information_matrix`)."""
    A = as_blocks(blocks)
    sel = as_indices(selected, A.shape[0], "selected")
    return core_information_matrix(A[sel], as_prior(F0, A.shape[2]))


def gram(A: np.ndarray) -> np.ndarray:
    """``Σ_i A_iᵀ A_i`` (m, m) of blocks (k, r, m): the one information matrix without a prior."""
    return core_information_matrix(A, np.zeros((A.shape[-1], A.shape[-1])))
