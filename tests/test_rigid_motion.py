import numpy as np
import pinocchio as pin
import pytest

from optcal.kinematics.rigid_motion import (
    adjoint_inverse,
    exp_so3,
    frame_error,
    inverse_transform,
    log_so3,
    matmul3,
    right_jacobian_inv_so3,
    right_jacobian_so3,
    rotate,
)

RNG = np.random.default_rng(0)
PHIS = np.concatenate([RNG.normal(size=(20, 3)), 1e-9 * RNG.normal(size=(3, 3)), np.zeros((1, 3))])


def test_exp_log_round_trip():
    np.testing.assert_allclose(log_so3(exp_so3(PHIS[:20] * 0.5)), PHIS[:20] * 0.5, atol=1e-12)


def test_right_jacobian_matches_pinocchio_and_finite_differences():
    for phi in PHIS:
        np.testing.assert_allclose(right_jacobian_so3(phi), pin.Jexp3(phi), atol=1e-12)
        # Exp(phi + h e_k) ≈ Exp(phi) Exp(Jr h e_k)
        h = 1e-6
        fd = np.stack([log_so3(exp_so3(phi).T @ exp_so3(phi + h * e)) / h for e in np.eye(3)], axis=1)
        np.testing.assert_allclose(right_jacobian_so3(phi), fd, atol=1e-5)


def test_inverse_right_jacobian_is_the_inverse():
    for phi in PHIS:
        if np.linalg.norm(phi) > 3.0:
            continue
        np.testing.assert_allclose(
            right_jacobian_inv_so3(phi) @ right_jacobian_so3(phi), np.eye(3), atol=1e-10
        )
        np.testing.assert_allclose(right_jacobian_inv_so3(phi), pin.Jlog3(exp_so3(phi)), atol=1e-9)


def test_adjoint_inverse_moves_twists_between_frames():
    T = frame_error(RNG.normal(size=3), RNG.normal(size=3))
    xi = RNG.normal(size=6)
    ad = pin.SE3(T[:3, :3], T[:3, 3]).inverse().action  # pinocchio orders twists [v; w] too
    np.testing.assert_allclose(adjoint_inverse(T) @ xi, ad @ xi, atol=1e-12)
    np.testing.assert_allclose(inverse_transform(T) @ T, np.eye(4), atol=1e-12)


def test_log_is_exact_near_pi_and_matches_scipy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([np.pi - rng.uniform(0, 0.2, 100), rng.uniform(0, np.pi, 100)])
    phi = axes * angles[:, None]
    R = exp_so3(phi)
    np.testing.assert_allclose(exp_so3(log_so3(R)), R, atol=1e-12)
    ref = Rotation.from_matrix(R).as_rotvec()
    np.testing.assert_allclose(log_so3(R), ref, atol=1e-9)


def test_stacked_3x3_products_equal_matmul():
    rng = np.random.default_rng(4)
    A, B = rng.normal(size=(5, 2, 3, 3)), rng.normal(size=(5, 2, 3, 3))
    np.testing.assert_allclose(matmul3(A, B), A @ B, atol=1e-14)
    np.testing.assert_allclose(matmul3(A, B[0, 0]), A @ B[0, 0], atol=1e-14)  # one matrix, broadcast
    for v in (rng.normal(size=3), np.array([0.0, 0.0, 0.3]), np.zeros(3)):
        np.testing.assert_allclose(rotate(A, v), A @ v, atol=1e-14)


def test_the_similarity_fit_recovers_a_known_scale_rotation_and_translation():
    """Umeyama's closed form on a known answer: scale, rotation and translation to rounding; a mirrored set
    still gets a rotation (no reflection), with the misfit it leaves."""
    from optcal.errors import ArgumentError
    from optcal.kinematics.rigid_motion import exp_so3
    from optcal.kinematics.similarity_fit import similarity_fit

    rng = np.random.default_rng(3)
    P = rng.normal(size=(40, 3))
    R = exp_so3(np.array([0.3, -1.2, 0.7]))
    Q = 1000.0 * P @ R.T + np.array([1.0, -2.0, 3.0])
    fit = similarity_fit(P, Q)
    np.testing.assert_allclose(fit.scale, 1000.0, rtol=1e-12)
    np.testing.assert_allclose(fit.R, R, atol=1e-12)
    np.testing.assert_allclose(fit.t, [1.0, -2.0, 3.0], atol=1e-9)
    assert fit.rms < 1e-9 and abs(np.linalg.det(fit.R) - 1) < 1e-12
    mirrored = similarity_fit(P, P * np.array([1.0, 1.0, -1.0]))
    assert abs(np.linalg.det(mirrored.R) - 1) < 1e-12 and mirrored.rms > 0.1  # no reflection is fitted
    with pytest.raises(ArgumentError, match="no spread"):
        similarity_fit(np.ones((5, 3)), P[:5])
