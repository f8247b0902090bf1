"""The two-step's estimating equations in closed form (optcal/solvers/two_step_terms.py), and
its statistics' batch over placements (each placement's numbers those it gets alone)."""

import dataclasses

import numpy as np
import pytest

from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.solvers.two_step_equations import fixed_point_covariance, fixed_point_equations
from optcal.solvers.two_step_terms import EstimatingTerms
from optcal.solvers.two_step_valley import valley_covariance, valley_covariances
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import corner_placements, leg_setup, random_poses, truth_away
from tests.test_prismatic import arm_setup, arm_truth


def _problem(setup, truth, position_only: bool):
    poses = simulate_measurements(setup, random_poses(setup, 12, seed=2), truth, seed=1)
    return build_problem(setup, dataclasses.replace(poses, has_orientation=not position_only))


@pytest.mark.parametrize("robot", ["leg", "prismatic arm"])
@pytest.mark.parametrize("position_only", [False, True])
def test_the_closed_form_parameter_derivative_is_the_central_differences_of_psi(robot, position_only):
    """``psi_x`` at three random parameter vectors away from the root (offsets ~1 deg, frames
    ~10 mm / 1 deg off), every parameter a column, against central differences (h = 1e-6)."""
    setup = leg_setup() if robot == "leg" else arm_setup()
    truth = truth_away(setup) if robot == "leg" else arm_truth(setup)
    problem = _problem(setup, truth, position_only)
    n = problem.n_parameters
    X = np.random.default_rng(0).normal(scale=0.015, size=(3, n))
    T = np.repeat(problem.T_world_tool_measured[None], 3, axis=0)
    analytic = EstimatingTerms(problem, X, T).psi_x(np.arange(n))
    h = 1e-6
    numeric = np.stack(
        [
            (fixed_point_equations(problem, X + h * e, T) - fixed_point_equations(problem, X - h * e, T)) / (2 * h)
            for e in np.eye(n)
        ],
        axis=2,
    )
    scale = np.abs(numeric).max(axis=(1, 2), keepdims=True)
    np.testing.assert_allclose(analytic / scale, numeric / scale, rtol=0, atol=1e-8)


def test_the_valley_of_many_placements_at_once_is_each_placements_own():
    """Three corner-recipe placements in one batch (their own joint readings): the first-order
    covariance and the valley covariance of each, as its own problem alone computes them."""
    _, problem, q_rad, x_true, T_true, y = corner_placements(range(3))
    own = np.flatnonzero(analyse_identifiability(problem).estimated)
    T = problem.noise.perturb(T_true, y)
    C = fixed_point_covariance(problem, x_true, T, own, q_rad)[:, own[:, None], own[None, :]]
    batch = valley_covariances(problem, x_true, own, C, q_rad)
    for p in range(3):
        alone = problem.replace(q_rad=q_rad[p], T_world_tool_measured=T[p])
        C_alone = fixed_point_covariance(alone, x_true[p], T[p][None], own)[0][np.ix_(own, own)]
        np.testing.assert_allclose(C[p], C_alone, rtol=1e-9, atol=0)
        valley = valley_covariance(alone, x_true[p], own, C_alone)
        np.testing.assert_allclose(batch[p].covariance, valley.covariance, rtol=1e-7, atol=0)
        np.testing.assert_allclose(batch[p].interval, valley.interval, rtol=1e-7)
        assert batch[p].corrected == valley.corrected and batch[p].capped == valley.capped


def test_the_written_out_cross_product_is_numpys_bit_for_bit():
    """``cross3`` (the derivative's cross products without np.cross's copies) gives np.cross's
    numbers exactly, broadcast either way and along a middle axis or the last."""
    from optcal.solvers.two_step_terms import cross3

    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(4, 5, 3, 2)), rng.normal(size=(4, 5, 3, 1))
    np.testing.assert_array_equal(cross3(a, b), np.cross(a, b, axis=2), strict=True)
    np.testing.assert_array_equal(cross3(b, a), np.cross(b, a, axis=2), strict=True)
    p, w = rng.normal(size=(4, 5, 3)), rng.normal(size=(4, 1, 3))
    np.testing.assert_array_equal(cross3(p, w, axis=-1), np.cross(p, w), strict=True)
