"""Honest uncertainties: over many seeds, estimate error / reported std looks like N(0, 1).

Deterministic (fixed seeds), so these either pass or fail for good. Sample
sizes are chosen so that a 10 % band is >= 4 standard errors of an RMS
(sd ≈ 1/sqrt(2N)): 1000 runs for per-parameter bands.
"""

import numpy as np

from optcal.files.units import transform_to_xyz_rpy
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.kinematics.rigid_motion import frame_error
from optcal.solvers import solve_lm
from optcal.synthetic.simulation import Truth, simulate_measurements
from tests.helpers import datum_truth, leg_setup, random_poses, truth_away, truth_vector

NOISE_LEVELS_MM = (0.1, 0.25, 0.5, 1.0)


def test_errors_over_reported_std_are_standard_normal_over_1000_seeds():
    z, err_over_cr = [], []
    for level, sigma_mm in enumerate(NOISE_LEVELS_MM):
        # orientation noise scaled like the iiwa's (0.01 deg at 0.15 mm)
        setup = leg_setup(noise={"position_mm": sigma_mm, "orientation_deg": sigma_mm / 15.0})
        poses = random_poses(setup, 48, seed=100 + level)
        truth = truth_away(setup, mm=5.0, deg=1.0, seed=level)
        x_true = truth_vector(setup, *datum_truth(setup, truth))
        ident = analyse_identifiability(build_problem(setup, poses))
        est = ident.estimated
        for seed in range(250):
            meas = simulate_measurements(setup, poses, truth, seed=1000 * level + seed)
            problem = build_problem(setup, meas)
            if seed == 0:
                # Cramér-Rao sigma at the truth
                F = problem.jacobian(x_true)[:, est]
                sigma_cr = np.sqrt(np.diag(np.linalg.inv(F.T @ F)))
            result = solve_lm(problem, ident)
            assert result.converged
            err = result.x[est] - x_true[est]
            z.append(err / result.std[est])
            err_over_cr.append(err / sigma_cr)
    z = np.array(z)
    per_param = np.sqrt(np.mean(z**2, axis=0))
    pooled = np.sqrt(np.mean(z**2))
    assert 0.93 <= pooled <= 1.07, pooled
    assert np.all((per_param >= 0.8) & (per_param <= 1.2)), per_param
    rmse_over_cr = np.sqrt(np.mean(np.array(err_over_cr) ** 2, axis=0))
    np.testing.assert_allclose(rmse_over_cr, 1.0, atol=0.10)
    assert np.all(np.abs(z.mean(axis=0)) < 4.0 / np.sqrt(len(z)))  # unbiased within 4 standard errors


def test_priors_on_base_and_tool_determine_all_offsets_with_honest_std():
    """The lab's datum: the nominal frames are the truth measured with the prior's noise."""
    std_mm, std_deg = 0.05, 0.01
    nominal = leg_setup()
    truth0 = truth_away(nominal, mm=5.0, deg=1.0)
    poses = random_poses(nominal, 48, seed=11)
    rng = np.random.default_rng(5)
    z = []
    for seed in range(200):
        tables = {}
        for group, T in (("base", truth0.T_world_base), ("tool", truth0.T_foot_tool)):
            err = frame_error(rng.normal(0, std_mm / 1000, 3), np.deg2rad(rng.normal(0, std_deg, 3)))
            xyz, rpy = transform_to_xyz_rpy(T @ err)
            tables[group] = {
                "xyz_m": xyz.tolist(),
                "rpy_rad": rpy.tolist(),
                "prior_std_xyz_mm": [std_mm] * 3,
                "prior_std_rot_deg": [std_deg] * 3,
            }
        setup = leg_setup(**tables)
        truth = Truth(truth0.offsets_rad, truth0.T_world_base, truth0.T_foot_tool)
        result = solve_lm(build_problem(setup, simulate_measurements(setup, poses, truth, seed=seed)))
        assert result.converged
        assert result.identifiability.n_estimated == 18
        x_true = truth_vector(setup, truth.offsets_rad, truth.T_world_base, truth.T_foot_tool)
        z.append((result.x - x_true) / result.std)
    z = np.array(z)
    per_param = np.sqrt(np.mean(z**2, axis=0))
    assert np.all((per_param >= 0.8) & (per_param <= 1.2)), per_param
    assert 0.93 <= np.sqrt(np.mean(z**2)) <= 1.07
