"""Issue 24, must show: leg_trajectory.yaml played as a joint_trajectory_controller plays it, on three placements.

The written file is read back as a ROS 2 ``JointTrajectory`` and sampled every
1 ms with the controller's splines (quintics: the points carry accelerations,
:mod:`optcal.planners.session.controller_interpolation`). Along that path:
every dwell is still to 0.001°, every instant is within the limb's limits and
its usable speed and acceleration, the path is the checked one (0.05°), and
the iiwa's closed-form IK at the planned elbow angle (and at both ends of the
elbow band) is continuous, within its limits and clear of the leg.
"""

from __future__ import annotations

import numpy as np
import pytest

from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.plan.session_plan import plan_session
from optcal.planners.session.controller_interpolation import parse_joint_trajectory_yaml, sample_trajectory
from optcal.planners.session.session_export import leg_trajectory_yaml
from optcal.planners.session.session_settings import session_settings_of
from tests.fixture_cache import cached
from tests.helpers import leg_setup

pytestmark = pytest.mark.xdist_group("session_playback")  # its module fixture built once (--dist loadgroup)

PLACEMENTS = {  # the limb's base in the iiwa's frame [m]: the README's, and two others
    "readme": [0.95, 0.0, 0.55],
    "left, lower": [0.9, 0.12, 0.5],
    "right, higher": [1.0, -0.1, 0.62],
}
DT_S = 1e-3


@pytest.fixture(scope="module", params=list(PLACEMENTS))
def played(request):
    setup = leg_setup(
        base={"xyz_m": PLACEMENTS[request.param], "rpy_rad": [0.0, -1.5708, 0.0]}, session={"dwell_s": 1.0}
    )
    s = cached(  # kept between runs: tests/fixture_cache.py
        request.config,
        f"test_session_playback.played[{request.param}]",
        lambda: plan_session(setup, 6, pool_size=800, seed=2, session=True).session,
    )
    traj = parse_joint_trajectory_yaml(leg_trajectory_yaml(s))  # the file, as the controller reads it
    t = np.arange(0.0, traj.duration_s + 0.2, DT_S)
    q, qd, qdd = sample_trajectory(traj, t)
    return setup, s, traj, t, q, qd, qdd


def test_the_file_carries_accelerations_and_ends_where_the_session_ends(played):
    _, s, traj, *_ = played
    assert traj.accelerations is not None  # the controller then plays quintics
    np.testing.assert_allclose(traj.duration_s, s.total_time_s, atol=1e-8)
    np.testing.assert_allclose(traj.positions[[0, -1]], [s.home_rad, s.home_rad], atol=1e-12)


def test_every_dwell_is_still(played):
    _, s, _, t, q, qd, _ = played
    measured = np.flatnonzero(s.waypoint_measure > 0)
    assert measured.size == s.n_poses
    for i in measured:
        still = (t >= s.t_s[i]) & (t <= s.t_s[i] + s.dwell_s)
        assert still.sum() >= 0.99 * s.dwell_s / DT_S
        drift_deg = np.rad2deg(np.abs(q[still] - s.waypoint_q_rad[i]).max())
        assert drift_deg < 0.001, (i, drift_deg)
        assert np.abs(qd[still]).max() < 1e-9


def test_every_instant_is_within_the_limbs_limits_speed_and_acceleration(played):
    setup, _, _, _, q, qd, qdd = played
    st = session_settings_of(setup)
    n = setup.chain.n_joints
    assert np.all(q >= setup.chain.lower_rad - 1e-12) and np.all(q <= setup.chain.upper_rad + 1e-12)
    assert np.all(np.abs(qd) <= st.usable_speed_rad_s[:n] * (1 + 1e-6))
    assert np.all(np.abs(qdd) <= st.usable_acceleration_rad_s2[:n] * (1 + 1e-6))


def test_the_played_path_is_the_checked_one(played):
    _, s, _, t, q, _, _ = played
    q_plan = s.motion.at(t)[0]
    assert np.rad2deg(np.abs(q - q_plan).max()) < 0.05


def test_the_measurer_follows_continuously_within_its_limits_and_clear(played):
    setup, s, _, t, q, _, _ = played
    st, p = session_settings_of(setup), plan_settings(setup)
    moving = np.ones(t.size, bool)
    for i in np.flatnonzero(s.waypoint_measure > 0):  # standing still: the pose itself, checked
        moving &= ~((t > s.t_s[i] + DT_S) & (t < s.t_s[i] + s.dwell_s - DT_S))
    tm, qm = t[moving], q[moving]
    arm = s.motion.session_arm
    k = np.clip(np.searchsorted(s.motion.start_s, tm, side="right") - 1, 0, len(s.motion.moves) - 1)
    psi = np.empty(tm.size)
    for m in np.unique(k):
        psi[k == m] = s.motion.moves[m].elbow_at(tm[k == m] - s.motion.start_s[m])
    lo, hi = (
        setup.measurer.lower_rad + p.measurer_margin_rad,
        setup.measurer.upper_rad - p.measurer_margin_rad,
    )
    n = setup.chain.n_joints
    for shift in (0.0, -st.elbow_band_rad, st.elbow_band_rad):
        qa = arm.solve(qm, psi + shift)
        assert np.all(np.isfinite(qa))
        assert np.all(qa >= lo - 1e-9) and np.all(qa <= hi + 1e-9)
        step = np.abs(np.diff(qa, axis=0))
        step = step[np.diff(tm) < 1.5 * DT_S].max(axis=0)  # consecutive samples of one move
        if shift == 0.0:  # the planned elbow: within the iiwa's usable speed and acceleration
            assert np.all(step <= 1.05 * st.usable_speed_rad_s[n:] * DT_S), np.rad2deg(step)
            even = (np.diff(tm)[1:] < 1.5 * DT_S) & (np.diff(tm)[:-1] < 1.5 * DT_S)
            acc = (np.abs(np.diff(qa, n=2, axis=0))[even] / DT_S**2).max(axis=0)
            assert np.all(acc <= 1.1 * st.usable_acceleration_rad_s2[n:]), np.rad2deg(acc)
        else:  # astray within the band: still continuous (no joint jumps a degree between two samples)
            assert np.all(step <= np.deg2rad(1.0)), np.rad2deg(step)
        _, clearance, why = arm.evaluate(qm, qa)
        assert set(why) == {"ok"} and clearance.min() >= p.clearance_m
