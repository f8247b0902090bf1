"""Issue 7: link lengths and a complete per-joint error model, identifiable subset, held-out validation."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from optcal.files.setup_file import with_geometry
from optcal.identification.problem_from_setup import build_problem
from optcal.kinematics.rigid_motion import frame_error
from optcal.results.calibrated_model import calibrated_urdf
from optcal.results.holdout import holdout_validation
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import Truth, simulate_measurements, true_poses
from tests.helpers import leg_setup, random_poses, truth_away


def geometric_truth(setup, length_mm=3.0, misalign_deg=(0.1, 0.5), seed=0, lengths_only=False):
    """A leg whose links are a few mm off and whose axes are misaligned by 0.1-0.5 deg."""
    rng = np.random.default_rng(seed)
    chain = setup.chain
    P = chain.placements.copy()
    for k in range(1, chain.n_joints):
        if lengths_only:
            t = P[k][:3, 3]
            if np.linalg.norm(t) > 0:
                P[k][:3, 3] = t + t / np.linalg.norm(t) * rng.choice([-1, 1]) * length_mm / 1000
            continue
        rho = rng.normal(0, length_mm / 1000, 3)
        phi = np.deg2rad(rng.uniform(*misalign_deg, 3) * rng.choice([-1, 1], 3))
        P[k] = P[k] @ frame_error(rho, phi)
    t0 = truth_away(setup, mm=5.0, deg=1.0)
    return Truth(t0.offsets_rad, t0.T_world_base, t0.T_foot_tool, dataclasses.replace(chain, placements=P))


@pytest.mark.parametrize("level", ["lengths", "full"])
def test_geometry_jacobian_matches_finite_differences(level):
    setup = with_geometry(leg_setup(), level)
    meas = simulate_measurements(setup, random_poses(setup, 10), geometric_truth(setup), seed=1)
    problem = build_problem(setup, meas)
    x = np.random.default_rng(3).normal(0, 0.02, problem.n_parameters)
    J = problem.jacobian(x)
    h = 1e-7
    J_fd = np.stack(
        [(problem.residual(x + h * e) - problem.residual(x - h * e)) / (2 * h) for e in np.eye(x.size)], 1
    )
    scale = np.maximum(np.abs(J).max(axis=0), 1.0)
    np.testing.assert_allclose(J / scale, J_fd / scale, atol=1e-7)


@pytest.mark.parametrize("backend", ["pinocchio", "torch"])
def test_geometry_problems_evaluate_alike_on_every_backend(backend):
    """Chains with moved joint placements (each geometry step) are evaluated by the backend's
    own model of those placements: pinocchio rebuilds its model, torch its tensors."""
    if backend == "torch":
        pytest.importorskip("torch")
    setup = with_geometry(leg_setup(), "full")
    meas = simulate_measurements(setup, random_poses(setup, 8), geometric_truth(setup), seed=1)
    ref = build_problem(setup, meas)
    other = build_problem(setup, meas, backend=backend)
    for seed in (3, 4):  # two geometry errors in a row: no stale model is reused
        x = np.random.default_rng(seed).normal(0, 0.02, ref.n_parameters)
        np.testing.assert_allclose(other.residual(x), ref.residual(x), atol=1e-10)
        np.testing.assert_allclose(other.jacobian(x), ref.jacobian(x), atol=1e-8)


def test_full_model_of_the_leg_keeps_30_parameters_and_says_what_it_drops():
    setup = with_geometry(leg_setup(), "full")
    problem = build_problem(setup, random_poses(setup, 60))
    result = solve_calibration(setup, simulate_measurements(setup, random_poses(setup, 60), geometric_truth(setup)))
    ident = result.identifiability
    assert ident.n_parameters == 54 and ident.rank == 30 and ident.n_estimated == 30  # 4 n + 6 for 6R
    # the parallel pitch axes q3, q4, q5: their placement rotations about y are joint offsets
    assert "geom.q4.ry ≡ offset.q4" in ident.unidentifiable
    assert "geom.q5.ry ≡ offset.q5" in ident.unidentifiable
    assert result.converged  # no singular fit despite the parallel axes
    assert np.all(np.isfinite(result.std[ident.estimated]))
    del problem


def test_lengths_model_recovers_link_length_errors_within_their_std():
    setup = with_geometry(leg_setup(), "lengths")
    truth = geometric_truth(setup, length_mm=3.0, lengths_only=True)
    result = solve_calibration(setup, simulate_measurements(setup, random_poses(setup, 64, seed=2), truth, seed=3))
    for joint in ("q4", "q5"):
        k = setup.chain.joint_names.index(joint)
        true_err = np.linalg.norm(truth.chain.placements[k][:3, 3]) - np.linalg.norm(
            setup.chain.placements[k][:3, 3]
        )
        name = f"geom.{joint}.length"
        assert abs(result.value(name) - true_err) < 4 * result.std_of(name), name
        assert abs(true_err) > 50 * result.std_of(name)  # and it is clearly resolved


def test_full_model_brings_held_out_residuals_to_the_noise_floor():
    setup = leg_setup()
    truth = geometric_truth(setup)
    meas = simulate_measurements(setup, random_poses(setup, 200, seed=4), truth, seed=5)
    table = holdout_validation(setup, meas, 0.2).to_json()["levels"]
    floor = np.sqrt(3) * 0.15  # rms of a 3-D position error with 0.15 mm per axis
    assert table["offsets"]["held_out"]["position_mm"]["rms"] > 3 * floor  # the paper's situation
    held = table["full"]["held_out"]["position_mm"]["rms"]
    assert held < 1.10 * floor, held
    assert table["full"]["n_estimated"] == 30


def test_full_model_predicts_new_poses_of_the_true_robot_within_its_std():
    """The recovered geometry matches the truth: predictions at unseen poses, datum-free."""
    setup = with_geometry(leg_setup(), "full")
    truth = geometric_truth(setup, seed=1)
    result = solve_calibration(setup, simulate_measurements(setup, random_poses(setup, 120, seed=6), truth, seed=7))
    new = random_poses(setup, 30, seed=8)
    T_true = true_poses(setup, new.q_rad, truth)
    design = result.problem.replace(q_rad=new.q_rad, T_world_tool_measured=None, pose_labels=None)
    T_hat = design.predict(result.x)
    est = result.identifiability.estimated
    J = design.pose_jacobians(result.x)[:, :3, :][:, :, est] * setup.noise.sigma_position_m  # m per unit x
    C = result.covariance[np.ix_(est, est)]
    z = []
    for i in range(new.n_poses):
        S = J[i] @ C @ J[i].T
        e = T_hat[i, :3, 3] - T_true[i, :3, 3]
        z.append(e @ np.linalg.solve(S, e))
    # chi-square with 3 dof per pose: mean 3
    assert 2.0 < np.mean(z) < 4.2, np.mean(z)


def test_calibrated_urdf_of_the_full_model_reproduces_its_fk(tmp_path):
    setup = with_geometry(leg_setup(), "full")
    poses = random_poses(setup, 60)
    result = solve_calibration(setup, simulate_measurements(setup, poses, geometric_truth(setup)))
    T_wb, T_ft = result.frames()
    offsets = result.x[setup.parameters.group_indices("offset")]
    (tmp_path / "c.urdf").write_text(calibrated_urdf(result.problem.chain_at(result.x), T_wb, T_ft, offsets))
    model = pin.buildModelFromUrdf(str(tmp_path / "c.urdf"))
    data = model.createData()
    expected = result.problem.predict(result.x)
    for i, q in enumerate(poses.q_rad):
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(data.oMf[model.getFrameId("tool")].homogeneous, expected[i], atol=1e-9)
