import numpy as np
from scipy.spatial.transform import Rotation

from optcal.files.units import (
    kuka_abc_deg_to_matrix,
    matrix_to_kuka_abc_deg,
    matrix_to_rpy_rad,
    rpy_rad_to_matrix,
)


def _Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_kuka_abc_is_rz_ry_rx():
    a, b, c = 30.0, -20.0, 75.0
    expected = _Rz(np.deg2rad(a)) @ _Ry(np.deg2rad(b)) @ _Rx(np.deg2rad(c))
    np.testing.assert_allclose(kuka_abc_deg_to_matrix([a, b, c]), expected, atol=1e-15)


def test_urdf_rpy_is_rz_ry_rx_of_yaw_pitch_roll():
    r, p, y = 0.3, -1.2, 2.0
    np.testing.assert_allclose(rpy_rad_to_matrix([r, p, y]), _Rz(y) @ _Ry(p) @ _Rx(r), atol=1e-15)


def test_round_trips_are_exact_as_matrices_even_near_gimbal_lock():
    rng = np.random.default_rng(0)
    R = Rotation.random(200, random_state=1).as_matrix()
    # include the gimbal-lock neighbourhood a horizontal leg lives in (B = ±90°)
    abc = rng.uniform(-180, 180, size=(50, 3))
    abc[:, 1] = 90.0 - rng.uniform(0, 1e-6, 50)
    R = np.concatenate([R, kuka_abc_deg_to_matrix(abc)])
    np.testing.assert_allclose(kuka_abc_deg_to_matrix(matrix_to_kuka_abc_deg(R)), R, atol=1e-12)
    np.testing.assert_allclose(rpy_rad_to_matrix(matrix_to_rpy_rad(R)), R, atol=1e-12)


def test_kuka_abc_matches_scipys_intrinsic_zyx():
    abc = np.random.default_rng(2).uniform(-180, 180, size=(50, 3))
    np.testing.assert_allclose(
        kuka_abc_deg_to_matrix(abc), Rotation.from_euler("ZYX", abc, degrees=True).as_matrix(), atol=1e-14
    )
