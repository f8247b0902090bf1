"""The time law of a move (issue 24): known answers, its derivatives, its limits, its inverse; a move's pace."""

from __future__ import annotations

import numpy as np
import pytest

from optcal.errors import ArgumentError
from optcal.planners.session.time_law import path_derivative_bounds, speed_only_duration, time_law
from optcal.planners.session.timed_move import PACE_SLOPE, Pace

RNG = np.random.default_rng(24)


def _fine(law, k: int, n: int = 20001):
    t = np.linspace(0.0, law.duration_s[k], n)
    return (t, *law.sample(np.full(t.size, k), t))


def test_a_straight_move_has_the_closed_form_duration():
    """Limb-like moves (d2 = 0): V = min v/d1, A = min a/d1, T = 1/V + 3V/(2A) with a cruise, else sqrt(6/A)."""
    v, a = np.array([0.2, 0.3]), np.array([0.4, 1.0])
    d1 = np.array([[1.0, 0.5], [0.05, 0.0]])
    law = time_law(d1, np.zeros_like(d1), v, a)
    V, A = 0.2, 0.4  # the first joint limits both
    np.testing.assert_allclose(law.duration_s[0], 1 / V + 1.5 * V / A, rtol=1e-12)
    A2 = 0.4 / 0.05  # a short move: no cruise, peak rate sqrt(2A/3) < v/d1
    np.testing.assert_allclose(law.duration_s[1], np.sqrt(6 / A2), rtol=1e-12)
    np.testing.assert_allclose(law.rate_1_s[1], np.sqrt(2 * A2 / 3), rtol=1e-12)


def test_the_law_goes_from_rest_to_rest_and_its_rates_are_its_derivatives():
    law = time_law(RNG.uniform(0.1, 2, (5, 4)), RNG.uniform(0, 3, (5, 4)), np.full(4, 0.3), np.full(4, 0.8))
    for k in range(law.n_moves):
        t, s, sd, sdd = _fine(law, k)
        np.testing.assert_allclose([s[0], s[-1]], [0.0, 1.0], atol=1e-12)
        np.testing.assert_allclose([sd[0], sd[-1], sdd[0], sdd[-1]], 0.0, atol=1e-12)
        assert np.all(np.diff(s) >= -1e-15) and np.all(sd >= 0)
        h = t[1] - t[0]
        np.testing.assert_allclose(np.gradient(s, h)[1:-1], sd[1:-1], atol=1e-6)
        np.testing.assert_allclose(np.gradient(sd, h)[2:-2], sdd[2:-2], atol=5e-3 * max(1.0, np.abs(sdd).max()))
        np.testing.assert_allclose(law.sample([k], [-1.0])[0], 0.0)  # at rest before and after
        np.testing.assert_allclose(law.sample([k], [law.duration_s[k] + 1])[0], 1.0)


def test_every_joint_keeps_its_speed_and_acceleration_bound_and_one_of_them_is_reached():
    d1, d2 = RNG.uniform(0.05, 2, (40, 6)), RNG.uniform(0, 4, (40, 6))
    v, a = RNG.uniform(0.1, 0.5, 6), RNG.uniform(0.3, 2, 6)
    law = time_law(d1, d2, v, a)
    for k in range(law.n_moves):
        _, _, sd, sdd = _fine(law, k, 4001)
        speed = d1[k] * sd.max() / v
        acc = (d2[k] * sd[:, None] ** 2 + d1[k] * np.abs(sdd)[:, None]).max(axis=0) / a
        assert np.all(speed <= 1 + 1e-9) and np.all(acc <= 1 + 1e-9), (speed, acc)
        assert max(speed.max(), acc.max()) > 0.97  # least time: some bound is (nearly) active


def test_time_at_inverts_the_law():
    law = time_law(RNG.uniform(0.1, 2, (3, 2)), RNG.uniform(0, 1, (3, 2)), np.full(2, 0.2), np.full(2, 0.5))
    s = np.linspace(0, 1, 41)
    for k in range(3):
        t = law.time_at(np.full(s.size, k), s)
        assert np.all(np.diff(t) > 0)
        np.testing.assert_allclose(law.sample(np.full(s.size, k), t)[0], s, atol=1e-12)
        a, b = law.breakpoints(k)
        assert 0 < a <= b < 1


def test_a_joint_that_does_not_move_and_a_move_of_length_zero():
    law = time_law([[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]], [0.2, 0.2], [0.5, 0.5])
    assert law.duration_s[0] == 0.0 and law.duration_s[1] > 0
    np.testing.assert_allclose(law.sample([0, 0], [0.0, 3.0])[1:], 0.0)


@pytest.mark.parametrize(
    ("d1", "d2", "v", "a"),
    [([[1.0]], [[0.0]], [0.0], [1.0]), ([[1.0]], [[0.0]], [1.0], [-1.0]), ([[1.0, 1.0]], [[0.0]], [1.0], [1.0])],
)
def test_bad_limits_are_refused(d1, d2, v, a):
    with pytest.raises(ArgumentError):
        time_law(d1, d2, v, a)


def test_derivative_bounds_of_a_sampled_path_and_the_speed_only_time():
    s = np.linspace(0, 1, 2001)
    q = np.stack([0.3 * s, np.sin(2 * s)], axis=1)
    d1, d2 = path_derivative_bounds(q, s[1] - s[0])
    np.testing.assert_allclose(d1, [0.3, 2.0], rtol=1e-3)
    np.testing.assert_allclose(d2, [0.0, 4.0], rtol=1e-3, atol=1e-9)  # |sin 2s| peaks at s = pi / 4
    np.testing.assert_allclose(speed_only_duration(q, [0.1, 1.0]), 3.0, rtol=1e-9)  # the first joint is slowest


def test_a_pace_is_monotone_smooth_in_log_and_inverts():
    s = np.linspace(0, 1, 801)
    q = np.stack([s, 0.5 * np.tanh(30 * (s - 0.6))], axis=1)  # a joint racing near s = 0.6
    pace = Pace.of(q, np.array([1.0, 1.0]))
    assert np.all(np.diff(pace.u_grid) > 0) and pace.u_grid[0] == 0 and pace.u_grid[-1] == pytest.approx(1.0)
    slope = np.abs(np.diff(np.log(pace.rho))) / (s[1] - s[0])
    assert slope.max() <= PACE_SLOPE * (1 + 1e-9)
    # u advances fastest in s (the move goes slowest) where the second joint races
    assert abs(s[np.argmax(pace.rho)] - 0.6) < 0.01
    integral = np.sum(0.5 * (pace.rho[1:] + pace.rho[:-1])) * (s[1] - s[0])
    np.testing.assert_allclose(integral, 1.0, rtol=1e-9)
    ss = RNG.uniform(0, 1, 200)
    back, g1, g2 = pace.s_of_u(pace.u_of_s(ss))
    np.testing.assert_allclose(back, ss, atol=1e-12)
    h = 1e-8
    u = pace.u_of_s(ss)
    inner = np.abs(ss - np.round(ss / (s[1] - s[0])) * (s[1] - s[0])) > 1e-5  # away from the grid's nodes
    fd = (pace.s_of_u(u + h)[0] - pace.s_of_u(u - h)[0]) / (2 * h)
    np.testing.assert_allclose(g1, fd, rtol=1e-5)
    fd2 = (pace.s_of_u(u + h)[1] - pace.s_of_u(u - h)[1]) / (2 * h)
    np.testing.assert_allclose(g2[inner], fd2[inner], rtol=1e-4, atol=1e-6 * np.abs(g2).max())
