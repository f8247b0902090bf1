"""The controller's view of a joint trajectory: splines through positions, velocities, accelerations."""

from __future__ import annotations

import numpy as np
import pytest

from optcal.errors import DataError
from optcal.planners.session.controller_interpolation import (
    JointTrajectory,
    parse_joint_trajectory_yaml,
    sample_trajectory,
)

RNG = np.random.default_rng(7)


def _poly(coef, t, d=0):
    """A polynomial per joint (coef: (degree+1, n), low to high) and its derivative d."""
    c = np.polynomial.polynomial
    return np.stack([c.polyval(t, c.polyder(coef[:, j], d) if d else coef[:, j]) for j in range(coef.shape[1])], -1)


@pytest.mark.parametrize("degree", [1, 3, 5])
def test_a_polynomial_of_the_splines_degree_is_reproduced_exactly(degree):
    """Known answer: points sampled from a polynomial of degree 1/3/5 with what the spline needs."""
    coef = RNG.normal(size=(degree + 1, 3))
    t = np.sort(RNG.uniform(0, 4, 6))
    t[0] = 0.0
    traj = JointTrajectory(
        ("a", "b", "c"),
        t,
        _poly(coef, t),
        _poly(coef, t, 1) if degree >= 3 else None,
        _poly(coef, t, 2) if degree == 5 else None,
    )
    tt = np.linspace(0, t[-1], 401)[1:-1]
    q, qd, qdd = sample_trajectory(traj, tt)
    np.testing.assert_allclose(q, _poly(coef, tt), atol=1e-9)
    np.testing.assert_allclose(qd, _poly(coef, tt, 1), atol=1e-8)
    if degree > 1:
        np.testing.assert_allclose(qdd, _poly(coef, tt, 2), atol=1e-7)


@pytest.mark.parametrize("with_acc", [False, True])
def test_velocity_and_acceleration_are_the_derivatives_of_the_sampled_path(with_acc):
    t = np.array([0.0, 0.7, 1.1, 2.5])
    p = RNG.normal(size=(4, 2))
    traj = JointTrajectory(("a", "b"), t, p, RNG.normal(size=(4, 2)), RNG.normal(size=(4, 2)) if with_acc else None)
    tt = np.linspace(0.01, 2.49, 300)
    h = 1e-6
    q, qd, qdd = sample_trajectory(traj, tt)
    qp, qdp, _ = sample_trajectory(traj, tt + h)
    qm, qdm, _ = sample_trajectory(traj, tt - h)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * h), atol=1e-5)
    # through every point, with its velocity (and acceleration)
    q, qd, qdd = sample_trajectory(traj, t[1:-1] + 1e-12)
    np.testing.assert_allclose(q, p[1:-1], atol=1e-9)
    np.testing.assert_allclose(qd, traj.velocities[1:-1], atol=1e-6)
    if with_acc:
        np.testing.assert_allclose(qdd, traj.accelerations[1:-1], atol=1e-4)


def test_outside_the_trajectory_the_end_points_are_held():
    traj = JointTrajectory(("a",), np.array([0.0, 1.0]), np.array([[0.0], [1.0]]), np.array([[0.0], [2.0]]))
    q, qd, qdd = sample_trajectory(traj, np.array([-1.0, 0.0, 1.0, 5.0]))
    np.testing.assert_allclose(q[:, 0], [0, 0, 1, 1])
    np.testing.assert_allclose(qd, 0)
    np.testing.assert_allclose(qdd, 0)


def test_the_yaml_message_is_read_with_its_times():
    text = """header:
  frame_id: ''
joint_names:
  - q1
  - q2
points:
  - positions: [0, 0]
    velocities: [0, 0]
    time_from_start: {sec: 0, nanosec: 0}
  - positions: [0.5, -0.25]
    velocities: [0, 0]
    time_from_start: {sec: 2, nanosec: 500000000}
"""
    traj = parse_joint_trajectory_yaml(text)
    assert traj.joint_names == ("q1", "q2") and traj.accelerations is None
    np.testing.assert_allclose(traj.t_s, [0, 2.5])
    q, _, _ = sample_trajectory(traj, np.array([1.25]))
    np.testing.assert_allclose(q, [[0.25, -0.125]])  # a cubic between two rests is symmetric


@pytest.mark.parametrize(
    ("t", "message"),
    [([0.0, 1.0, 1.0], "point 3 of the joint trajectory is not later than point 2"),
     ([0.0, 2.0, 1.0], "time_from_start must strictly increase")],
)
def test_times_that_do_not_increase_are_refused_as_the_controller_refuses_them(t, message):
    with pytest.raises(DataError, match=message):
        JointTrajectory(("a",), np.array(t), np.zeros((3, 1)))
