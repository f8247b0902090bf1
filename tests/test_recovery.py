"""Known-answer recovery on synthetic robots (noise-free data)."""

import numpy as np
import pytest

from optcal.files.pose_set import PoseSet
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import true_poses
from tests.helpers import datum_truth, leg_setup, random_poses, truth_away, truth_vector


def _exact(setup, poses, truth, orientation=True):
    return PoseSet(poses.joint_names, poses.q_rad, true_poses(setup, poses.q_rad, truth), orientation)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noise_free_recovery_from_20mm_5deg_away_in_the_datum_convention(seed):
    setup = leg_setup()
    truth = truth_away(setup, mm=20.0, deg=5.0, seed=seed)
    result = solve_calibration(setup, _exact(setup, random_poses(setup, 40, seed=seed), truth))
    assert result.converged
    offsets, T_wb, T_ft = datum_truth(setup, truth)
    x_true = truth_vector(setup, offsets, T_wb, T_ft)
    est = result.identifiability.estimated
    assert est.sum() == 16
    np.testing.assert_allclose(result.x[est], x_true[est], atol=1e-8)
    T_wb_hat, T_ft_hat = result.frames()
    np.testing.assert_allclose(T_wb_hat, T_wb, atol=1e-8)
    np.testing.assert_allclose(T_ft_hat, T_ft, atol=1e-8)
    assert result.after.position_mm.max() < 1e-6


def test_large_offsets_are_recovered_too():
    setup = leg_setup()
    truth = truth_away(setup, offsets=np.deg2rad([0.0, 8.0, -12.0, 15.0, -10.0, 0.0]))
    result = solve_calibration(setup, _exact(setup, random_poses(setup, 40, seed=9), truth))
    np.testing.assert_allclose(result.x[:6], truth.offsets_rad, atol=1e-8)


def test_exact_priors_on_base_and_tool_recover_all_six_offsets():
    raw_base = {"prior_std_xyz_mm": [0.0] * 3, "prior_std_rot_deg": [0.0] * 3}
    nominal = leg_setup()
    truth = truth_away(nominal, mm=20.0, deg=5.0)
    from optcal.files.units import transform_to_xyz_rpy

    tables = {}
    for group, T in (("base", truth.T_world_base), ("tool", truth.T_foot_tool)):
        xyz, rpy = transform_to_xyz_rpy(T)
        tables[group] = {"xyz_m": xyz.tolist(), "rpy_rad": rpy.tolist(), **raw_base}
    setup = leg_setup(**tables)
    result = solve_calibration(setup, _exact(setup, random_poses(setup, 40, seed=4), truth))
    assert result.converged
    np.testing.assert_allclose(result.x[:6], truth.offsets_rad, atol=1e-8)
    assert result.identifiability.determined_by[:6] == ("prior", "data", "data", "data", "data", "prior")
    assert np.all(np.isfinite(result.std[:6]))
    # tight (not zero) priors do the same
    for t in tables.values():
        t.update(prior_std_xyz_mm=[1e-6] * 3, prior_std_rot_deg=[1e-7] * 3)
    result = solve_calibration(leg_setup(**tables), _exact(setup, random_poses(setup, 40, seed=4), truth))
    np.testing.assert_allclose(result.x[:6], truth.offsets_rad, atol=1e-8)


def test_position_only_recovers_what_it_determines():
    setup = leg_setup()
    truth = truth_away(setup, mm=10.0, deg=2.0)
    result = solve_calibration(setup, _exact(setup, random_poses(setup, 60, seed=5), truth, orientation=False))
    offsets, T_wb, T_ft = datum_truth(setup, truth)
    np.testing.assert_allclose(result.x[1:5], offsets[1:5], atol=1e-8)
    np.testing.assert_allclose(result.frames()[0], T_wb, atol=1e-8)
    # the tool origin is determined, its orientation is not
    np.testing.assert_allclose(result.frames()[1][:3, 3], T_ft[:3, 3], atol=1e-8)
    assert np.all(np.isnan(result.std[-3:]))
