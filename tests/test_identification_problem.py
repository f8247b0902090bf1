"""The stacked identification Jacobian against finite differences, and invariants of the information."""

import numpy as np
import pytest

from optcal.identification.design_information import design_information
from optcal.identification.problem_from_setup import build_problem
from optcal.planners.design.design_criteria import information_matrix
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import _fd_jacobian, leg_setup, random_poses, truth_away


@pytest.mark.parametrize("orientation", [True, False])
@pytest.mark.parametrize("backend", ["numpy", "pinocchio"])
def test_analytic_jacobian_matches_finite_differences(orientation, backend):
    setup = leg_setup(
        base={"xyz_m": [0.95, 0, 0.55], "rpy_rad": [0, -1.5708, 0], "prior_std_xyz_mm": [0.1, 0.2, 0.3]}
    )
    poses = random_poses(setup, 12, seed=5)
    meas = simulate_measurements(setup, poses, truth_away(setup), seed=1, orientation=orientation)
    problem = build_problem(setup, meas, backend=backend)
    rng = np.random.default_rng(7)
    # away from the nominal, where rotation-vector Jacobians are not identity
    x = rng.normal(0, 0.08, problem.n_parameters)
    J = problem.jacobian(x)
    J_fd = _fd_jacobian(problem, x)
    scale = np.abs(J).max(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    np.testing.assert_allclose(J / scale, J_fd / scale, atol=2e-7)
    assert J.shape == (12 * (6 if orientation else 3) + 3, 18)


def test_information_grows_with_poses_and_ignores_order():
    """On the information the planner and the scorer use (DesignInformation, the planner's array API)."""
    setup = leg_setup()
    problem = build_problem(setup, random_poses(setup, 30, seed=2))
    info = design_information(problem)
    assert set(info.names) == set(setup.parameters.names) - {"offset.q1", "offset.q6"}
    F_all = info.information()
    logdet = []
    for n in (5, 6, 10, 20, 21, 30):
        F = info.information(np.arange(n))
        np.testing.assert_array_equal(F, information_matrix(info.blocks, np.arange(n), info.F0))
        sign, ld = np.linalg.slogdet(F)
        assert sign > 0
        logdet.append(ld)
    assert np.all(np.diff(logdet) > 0)
    perm = np.random.default_rng(0).permutation(30)
    shuffled = design_information(problem.subset(perm), identifiability=info.identifiability)
    np.testing.assert_allclose(shuffled.information(), F_all, rtol=1e-12, atol=1e-6)


def test_design_information_blocks_are_the_designs_jacobian_bit_for_bit():
    """A plan's blocks come from the identifiability analysis's own evaluation (issue 28): the same bits
    as the design's pose Jacobians; a measured problem's (whose orientation rows depend on the
    measurements) are still the design's, not the data's."""
    from optcal.files.pose_set import PoseSet
    from optcal.synthetic.simulation import true_poses

    setup = leg_setup()
    poses = random_poses(setup, 40, seed=5)
    measured = PoseSet(poses.joint_names, poses.q_rad, true_poses(setup, poses.q_rad, truth_away(setup)), True)
    for problem in (build_problem(setup, poses), build_problem(setup, measured)):
        x = problem.zero()
        info = design_information(problem, x)
        est = np.flatnonzero(info.identifiability.estimated)
        plain = problem.replace(T_world_tool_measured=None).pose_jacobians(x)[:, :, est]
        assert info.blocks.shape == plain.shape and info.blocks.tobytes() == plain.tobytes()
    assert problem.pose_jacobians(x).tobytes() != problem.replace(T_world_tool_measured=None).pose_jacobians(x).tobytes()


def test_residual_is_zero_at_the_truth_and_rows_are_noise_weighted():
    setup = leg_setup()
    poses = random_poses(setup, 8)
    truth = truth_away(setup)
    from optcal.files.pose_set import PoseSet
    from optcal.synthetic.simulation import true_poses

    exact = PoseSet(poses.joint_names, poses.q_rad, true_poses(setup, poses.q_rad, truth), True)
    problem = build_problem(setup, exact)
    from tests.helpers import truth_vector

    x_true = truth_vector(setup, truth.offsets_rad, truth.T_world_base, truth.T_foot_tool)
    np.testing.assert_allclose(problem.residual(x_true), 0, atol=1e-8)
    # a 1 mm shift along world x of one measurement moves that row by 1 mm / sigma
    moved = exact.T_world_tool.copy()
    moved[0, 0, 3] += 1e-3
    p2 = build_problem(setup, PoseSet(poses.joint_names, poses.q_rad, moved, True))
    np.testing.assert_allclose(p2.residual(x_true)[0], -1e-3 / setup.noise.sigma_position_m, rtol=1e-9)
