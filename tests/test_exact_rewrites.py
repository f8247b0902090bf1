"""The speed work's rewrites of the selection's linear algebra are exact (issue 28): the same
floating-point results as the calls they replace, so plans and certificates keep their bytes."""

import numpy as np
from scipy.linalg import solve_triangular

from optcal.planners.design.information_updates import logdet_unit_spd, logdet_unit_spd_last
from optcal.planners.design.triangular_solve import lower_inverse


def test_lower_inverse_is_solve_triangular_bit_for_bit():
    rng = np.random.default_rng(0)
    for m in (1, 2, 5, 16, 40):
        for _ in range(10):
            X = rng.standard_normal((m, m + 3))
            L = np.linalg.cholesky(X @ X.T + 1e-3 * np.eye(m))
            strided = np.zeros((m, 2 * m))
            strided[:, ::2] = L
            for order in (L, np.asfortranarray(L), strided[:, ::2]):
                ours, theirs = lower_inverse(order), solve_triangular(order, np.eye(m), lower=True)
                np.testing.assert_array_equal(ours, theirs)
                assert ours.flags.f_contiguous == theirs.flags.f_contiguous  # what follows sees the same layout
                np.testing.assert_allclose(ours @ order, np.eye(m), atol=1e-8)


def test_the_fallback_where_scipys_openblas_is_not_found_is_solve_triangular_too(monkeypatch):
    """Another platform, or a scipy built against another LAPACK: scipy.linalg.lapack's dtrtrs, the same bits."""
    from optcal.planners.design import triangular_solve

    monkeypatch.setattr(triangular_solve, "_ctypes_solve", lambda: None)
    triangular_solve._solver.cache_clear()
    try:
        assert triangular_solve.lapack_source() == "scipy.linalg.lapack"
        rng = np.random.default_rng(2)
        X = rng.standard_normal((7, 9))
        L = np.linalg.cholesky(X @ X.T + 1e-3 * np.eye(7))
        strided = np.zeros((7, 14))
        strided[:, ::2] = L
        for order in (L, np.asfortranarray(L), strided[:, ::2]):
            np.testing.assert_array_equal(lower_inverse(order), solve_triangular(order, np.eye(7), lower=True))
    finally:
        triangular_solve._solver.cache_clear()  # the next call finds scipy's OpenBLAS again


def test_stack_last_logdet_is_the_stacked_one_and_slogdet():
    rng = np.random.default_rng(1)
    W = rng.standard_normal((3, 7, 6, 16))
    S = np.eye(6) + np.matmul(W, W.transpose(0, 1, 3, 2))  # (3, 7, 6, 6), S ⪰ I
    last = logdet_unit_spd_last(np.ascontiguousarray(S.transpose(2, 3, 0, 1)))
    assert last.shape == (3, 7)
    np.testing.assert_array_equal(last.reshape(-1), logdet_unit_spd(S.reshape(-1, 6, 6)))
    np.testing.assert_allclose(last, np.linalg.slogdet(S)[1], rtol=1e-12)


def test_the_selection_imports_no_scipy_and_calls_scipys_own_lapack():
    """The planner's selection and the score do not import scipy (0.3-0.5 s), yet invert triangles with
    the routine scipy's wrapper calls (the bit-for-bit test above holds it against solve_triangular)."""
    import subprocess
    import sys

    probe = (
        "import sys; import optcal.planners.scoring.dataset_score, optcal.planners.plan.plan_design\n"
        "from optcal.planners.design.triangular_solve import lapack_source\n"
        "print(lapack_source()); print(sorted(m for m in sys.modules if m.startswith('scipy')))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.splitlines()
    if sys.platform.startswith("linux"):  # scipy's Linux wheels ship the OpenBLAS it is loaded from
        assert out[0] == "scipy's OpenBLAS through ctypes"
    assert out[1] == "[]"


def test_frank_wolfe_on_the_information_gradient_takes_the_blocks_gradients_steps():
    """∇f from the flattened informations (<M⁻¹, F_i>) differs from the blocks' ‖A_i L⁻ᵀ‖² in the last
    bits only: every Frank-Wolfe decision, hence every weight, is the same bit for bit."""
    from optcal.planners.design.frank_wolfe_relaxation import frank_wolfe
    from optcal.planners.design.relaxation_certificate import relaxation_gradient

    rng = np.random.default_rng(3)
    for n, m, k, prior in ((1200, 12, 10, 0.0), (900, 16, 24, 1e-2)):
        q = rng.uniform(-np.pi, np.pi, size=(n, 4))
        features = np.concatenate([np.cos(q), np.sin(q), np.sin(q[:, ::-1] + q), np.ones((n, 1))], axis=1)
        A = (features @ rng.standard_normal((6 * m, features.shape[1])).T).reshape(n, 6, m)
        A /= np.sqrt(np.einsum("nri,nri->i", A, A) / n * k)  # roughly whitened, as d_optimal_bound's are
        F0 = prior * np.eye(m)
        fast, status = frank_wolfe(A, F0, k, 1e-4 * m, np.inf)
        plain, _ = frank_wolfe(A, F0, k, 1e-4 * m, np.inf, gradient=lambda A, F, Linv: relaxation_gradient(A, Linv))
        assert status == "converged"
        np.testing.assert_array_equal(fast, plain)
