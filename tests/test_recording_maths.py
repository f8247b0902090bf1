"""The maths of an extraction on known answers: faults, stillness, the rotation mean, the clock offset,
the plan matching, a /tf chain, the [recording] settings."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from optcal.errors import DataError, SetupError
from optcal.kinematics.rigid_motion import exp_so3, log_so3
from optcal.recording.clock_offset import coarse_clock_offset, refine_clock_offset, velocity_on_grid
from optcal.recording.plan_matching import match_to_plan
from optcal.recording.plateau_detection import (
    intersect_intervals,
    plateau_intervals,
    still_intervals,
    union_intervals,
)
from optcal.recording.recording_settings import recording_settings
from optcal.recording.rotation_mean import rotation_mean
from optcal.recording.stream_faults import clean_stream, frozen_runs
from optcal.recording.tf_chain import compose_tf_path, tf_path
from tests.helpers import leg_setup

RNG = np.random.default_rng(11)


def test_clean_stream_sorts_and_removes_duplicates_and_counts_every_fault():
    t = np.arange(20) * 0.01
    v = RNG.normal(size=(20, 2))
    order = np.r_[0, 1, 3, 2, 4, 5, 6, 8, 7, 9:20]  # two arrivals out of order
    t_in = np.r_[t[order], t[5], t[6]]  # 5 recorded twice, 6 twice with other values
    v_in = np.r_[v[order], v[5:6], v[6:7] + 1.0]
    v_in[12] = np.nan  # a tracker's NaN
    s = clean_stream(t_in, v_in)
    # out of order: the two swapped arrivals and the two late copies
    assert s.counts == {"non_finite": 1, "out_of_order": 4, "duplicates": 1, "same_stamp": 1}
    assert np.all(np.diff(s.time_s) > 0) and s.n_samples == 19
    np.testing.assert_array_equal(s.values[6], v[6])  # the first of two messages with one stamp is kept
    assert s.period_s == pytest.approx(0.01)
    np.testing.assert_allclose(s.gaps, np.zeros((0, 2)))


def test_a_gap_is_a_silence_longer_than_ten_periods_and_frozen_runs_only_while_the_limb_moves():
    t = np.r_[np.arange(100) * 0.01, 1.5 + np.arange(100) * 0.01]
    v = RNG.normal(size=(200, 3))
    v[20:30] = v[19]  # a run during motion (t 0.20-0.29)
    v[150:170] = v[149]  # a run at rest (t 2.0-2.19)
    s = clean_stream(t, v)
    np.testing.assert_allclose(s.gaps, [[0.99, 1.5]])
    moving = lambda times: times < 1.2  # noqa: E731 - the limb moves in the first second only
    frozen = frozen_runs(s, moving)
    np.testing.assert_array_equal(np.flatnonzero(frozen), np.arange(20, 30))  # the run's first sample stays
    cut = s.without(frozen, "frozen")
    assert cut.counts["frozen"] == 10 and cut.n_samples == 190
    np.testing.assert_allclose(cut.gaps, [[0.19, 0.30], [0.99, 1.5]])


def test_still_stretches_are_where_every_window_stays_within_the_thresholds():
    t = np.arange(0, 10, 0.002)
    q = np.where(t < 3, 0.0, np.where(t < 4, (t - 3), 1.0))[:, None] * np.array([1.0, -2.0])  # a ramp 3-4 s
    q = q + 1e-5 * RNG.normal(size=q.shape)
    gaps = np.array([[7.0, 7.5]])
    keep = (t < 7.0) | (t > 7.5)
    s = still_intervals(t[keep], q[keep], [1e-3, 1e-3], 0.2, gaps)
    np.testing.assert_allclose(s.intervals, [[0, 3.0], [4.0, 7.0], [7.502, 9.998]], atol=0.003)
    assert s.stillest_ratio < 0.2
    moving = still_intervals(t, np.c_[np.sin(t)], [1e-3], 0.2, np.zeros((0, 2)))
    assert moving.intervals.shape == (0, 2) and moving.stillest_ratio > 1
    assert moving.stillest_column == 0 and moving.stillest_ptp > 1e-3


def test_plateaus_are_common_still_stretches_long_enough_and_trimmed():
    a = np.array([[0.0, 2.0], [3.0, 8.0]])
    b = np.array([[0.5, 4.0], [4.2, 4.6], [6.0, 9.0]])
    np.testing.assert_allclose(intersect_intervals(a, b), [[0.5, 2.0], [3.0, 4.0], [4.2, 4.6], [6.0, 8.0]])
    np.testing.assert_allclose(union_intervals(np.r_[b, a]), [[0.0, 9.0]])
    np.testing.assert_allclose(union_intervals([[5, 6], [0, 1], [0.5, 2]]), [[0, 2], [5, 6]])
    still, trimmed = plateau_intervals([a, b], 1.0, 0.25)
    np.testing.assert_allclose(still, [[0.5, 2.0], [3.0, 4.0], [6.0, 8.0]])
    np.testing.assert_allclose(trimmed, [[0.75, 1.75], [3.25, 3.75], [6.25, 7.75]])


def test_rotation_mean_is_the_centre_of_symmetric_scatter_and_knows_no_gimbal_lock():
    centre = Rotation.from_euler("ZYX", [40, 89.99, -170], degrees=True).as_matrix()  # KUKA B near 90 deg
    d = 1e-3 * RNG.normal(size=(200, 3))
    R = centre @ exp_so3(np.r_[d, -d])  # symmetric about the centre
    mean, dev = rotation_mean(R)
    np.testing.assert_allclose(log_so3(centre.T @ mean), 0, atol=1e-12)
    np.testing.assert_allclose(dev, np.r_[d, -d], atol=1e-8)
    # with noise: the mean's error is the noise's mean (to second order), its deviations zero-mean
    R = centre @ exp_so3(d)
    mean, dev = rotation_mean(R)
    np.testing.assert_allclose(log_so3(centre.T @ mean), d.mean(axis=0), atol=1e-8)
    np.testing.assert_allclose(dev.mean(axis=0), 0, atol=1e-8)


def _profile(t, starts, shape=1.0):
    """A tool velocity (N, 3): rest-to-rest bumps starting at ``starts`` (1 s each), other directions."""
    v = np.zeros((t.size, 3))
    for k, s in enumerate(starts):
        u = np.clip(t - s, 0, 1)
        bump = 30 * u**2 * (1 - u) ** 2 * shape
        v[:, k % 3] += bump * (1 + 0.3 * k)
    return v


def test_the_coarse_offset_finds_a_known_shift_across_a_gap():
    grid = np.arange(0, 30, 0.005)
    starts = [2, 5, 9, 12, 17, 21, 25]
    limb = _profile(grid, starts)
    measured = _profile(grid - 0.4, starts)  # the measurer's clock 0.4 s ahead
    measured[(grid > 9.7) & (grid < 10.2)] = np.nan  # a tracking-loss gap in a move
    c = coarse_clock_offset(grid, limb, measured, 5.0)
    assert c.offset_s == pytest.approx(0.4, abs=0.003)
    assert c.peak > 0.99 and c.second_ratio < 0.9
    speeds = coarse_clock_offset(grid, np.linalg.norm(limb, axis=1), np.linalg.norm(measured, axis=1), 5.0)
    assert speeds.offset_s == pytest.approx(0.4, abs=0.003)


def test_periodic_moves_make_an_ambiguous_coarse_offset():
    grid = np.arange(0, 30, 0.005)
    starts = np.arange(1, 28, 3.0)  # every move alike, every 3 s
    v = np.linalg.norm(_profile(grid, starts), axis=1)[:, None] / (1 + 0.3 * np.arange(len(starts))).max()
    v = np.zeros_like(grid)
    for s in starts:
        u = np.clip(grid - s, 0, 1)
        v += 30 * u**2 * (1 - u) ** 2
    c = coarse_clock_offset(grid, v, np.interp(grid - 0.4, grid, v), 5.0)
    assert c.second_ratio > 0.9 and abs(abs(c.second_offset_s - c.offset_s) - 3.0) < 0.05


def test_velocity_on_grid_is_nan_outside_the_stream_and_in_its_gaps():
    t = np.arange(1, 3, 0.01)
    p = np.c_[t**2, 0 * t, 0 * t]
    grid = np.arange(0, 4, 0.05)
    v = velocity_on_grid(t, p, np.array([[2.0, 2.2]]), grid)
    inside = (grid > 1.06) & (grid < 2.9) & ~((grid >= 2.0) & (grid <= 2.2))
    np.testing.assert_allclose(v[inside, 0], 2 * grid[inside], rtol=0.02)
    assert np.isnan(v[grid < 1.0]).all() and np.isnan(v[(grid >= 2.0) & (grid <= 2.2)]).all()


def test_the_refined_offset_is_the_least_squares_one_with_an_honest_std():
    """A known predictor (a 2-joint planar arm); the measurer noisy, 0.4 s ahead: GN lands on the
    brute-force minimum of the residuals, and over 40 seeds (one path, fresh noise) the
    error over the reported std is about N(0, 1)."""
    limb_t = np.arange(0, 12, 0.002)
    q = np.c_[np.sin(0.9 * limb_t) + 0.3 * np.sin(2.1 * limb_t), np.cos(0.5 * limb_t)]

    def predict(qq):
        T = np.zeros((qq.shape[0], 4, 4))
        T[:, :3, :3] = np.eye(3)
        T[:, 0, 3] = 0.4 * np.cos(qq[:, 0]) + 0.3 * np.cos(qq[:, 0] + qq[:, 1])
        T[:, 1, 3] = 0.4 * np.sin(qq[:, 0]) + 0.3 * np.sin(qq[:, 0] + qq[:, 1])
        T[:, 3, 3] = 1
        return T

    meas_t = np.arange(0.5, 11.5, 0.01) + 0.4
    true = predict(np.stack([np.interp(meas_t - 0.4, limb_t, q[:, k]) for k in range(2)], axis=1))
    sigma = 1e-4
    T = true.copy()
    T[:, :3, 3] += sigma * RNG.normal(size=(meas_t.size, 3))
    T[:, :3, :3] = exp_so3(1e-3 * RNG.normal(size=(meas_t.size, 3)))  # orientation noise (no information here)
    moves = (meas_t // 2).astype(int)
    r = refine_clock_offset(predict, limb_t, q, meas_t, T, moves, 0.38, sigma, 1e-3)
    grid = np.linspace(r.offset_s - 5e-5, r.offset_s + 5e-5, 201)
    cost = [np.sum((T[:, :3, 3] - predict(np.stack([np.interp(meas_t - o, limb_t, q[:, k]) for k in range(2)], 1))[:, :3, 3]) ** 2) for o in grid]
    assert abs(grid[int(np.argmin(cost))] - r.offset_s) <= 1e-6
    assert r.per_move_s.size == np.unique(moves).size and r.per_move_std_s is not None
    z = []
    for seed in range(40):
        noisy, rng = true.copy(), np.random.default_rng(seed)
        noisy[:, :3, 3] += sigma * rng.normal(size=(meas_t.size, 3))
        noisy[:, :3, :3] = exp_so3(1e-3 * rng.normal(size=(meas_t.size, 3)))
        est = refine_clock_offset(predict, limb_t, q, meas_t, noisy, moves, 0.38, sigma, 1e-3)
        z.append((est.offset_s - 0.4) / est.formal_std_s)
    assert 0.6 < np.std(z) < 1.4 and abs(np.mean(z)) < 0.6


def test_plan_matching_labels_loads_by_wrench_and_lists_far_repeats_and_missing():
    plan = np.deg2rad([[0, 0], [10, 0], [10, 0], [10, 0], [0, 20], [30, 30]])  # pose 2 with three loads
    w_plan = np.array([[0] * 6, [0] * 6, [40, 0, 0, 0, 0, 0], [0, 0, -40, 0, 0, 0], [0] * 6, [0] * 6], float)
    q = np.deg2rad([[0.1, 0], [10, 0.05], [10, 0], [10, 0], [0, 20], [0, 20.3], [50, 0]])
    w = np.array([[0] * 6, [1, 0, -39, 0, 0, 0], [0.5, 0, 0.2, 0, 0, 0], [41, 0, 0, 0, 0, 0], [0] * 6, [0] * 6, [0] * 6], float)
    m = match_to_plan(q, plan, np.deg2rad(1.0), w, w_plan)
    np.testing.assert_array_equal(m.row, [0, 3, 1, 2, 4, -1, -1])
    assert m.status == ("matched",) * 5 + ("repeat", "far")
    np.testing.assert_array_equal(m.missing, [5])
    # without a wrench stream: a pose's loads in measuring order
    m = match_to_plan(q[:4], plan, np.deg2rad(1.0))
    np.testing.assert_array_equal(m.row, [0, 1, 2, 3])


def test_a_tf_chain_composes_forward_and_inverted_edges_and_static_ones():
    def pose(R, p):
        q = Rotation.from_matrix(R).as_quat()
        return np.r_[p, q]

    t = np.arange(5) * 0.1
    R1 = [exp_so3([0, 0, 0.1 * k]) for k in range(5)]
    moving = {("base", "link1"): (t, np.array([pose(R, [0.1, 0, 0]) for R in R1]))}
    static = {("tip", "link1"): pose(exp_so3([0.3, 0, 0]), [0, 0.2, 0])}  # recorded the other way round
    path = tf_path([*moving, *static], "base", "tip", "/tf")
    assert path == [(("base", "link1"), True), (("tip", "link1"), False)]
    _, T = compose_tf_path(path, moving, static)
    E = np.eye(4)
    E[:3, :3], E[:3, 3] = exp_so3([0.3, 0, 0]), [0, 0.2, 0]
    for k in range(5):
        A = np.eye(4)
        A[:3, :3], A[:3, 3] = R1[k], [0.1, 0, 0]
        np.testing.assert_allclose(T[k], A @ np.linalg.inv(E), atol=1e-12)
    with pytest.raises(DataError, match="frame 'lbr_link_ee' of \\[recording\\] measurer_tf is not in /tf; its frames: base, link1, tip"):
        tf_path([*moving, *static], "base", "lbr_link_ee", "/tf")


def test_recording_settings_defaults_derive_from_the_noise_and_refuse_mistakes():
    s = recording_settings(leg_setup())
    assert (s.limb_topic, s.measurer_kind, s.measurer_topic, s.stamps) == (
        "/leg/joint_states", "joint_states", "/lbr/joint_states", "header")
    assert s.still_position_m == pytest.approx(10 * 0.15e-3) and s.max_scatter_position_m == pytest.approx(3 * 0.15e-3)
    assert np.degrees(s.still_orientation_rad) == pytest.approx(0.1)
    assert 0.05 < np.degrees(s.still_joint_rad) < 0.3  # 1.5 mm at the leg's reach
    s = recording_settings(leg_setup(recording={"measurer_pose": "/mocap", "still_position_mm": 2, "stamps": "receive"}))
    assert (s.measurer_kind, s.measurer_topic, s.still_position_m, s.stamps) == ("pose", "/mocap", 0.002, "receive")
    bad = [
        ({"measurer_pose": "/a", "measurer_joint_states": "/b"}, "keep one"),
        ({"stamps": "bag"}, "valid: 'header', 'receive'"),
        ({"min_dwell_s": 0.4}, "must exceed 2 trim_s"),
        ({"limb_joint_names": {"q9": "x"}}, "unknown joint 'q9'; model joints: q1"),
        ({"measurer_tf": {"parent": "a"}}, "needs child"),
        ({"window": 1}, "unknown key 'window' in \\[recording\\]"),
        ({"still_joint_deg": -1}, "still_joint_deg must be a finite number > 0"),
    ]
    for table, message in bad:
        with pytest.raises(SetupError, match=message):
            recording_settings(leg_setup(recording=table))


def test_a_plateau_with_too_few_samples_or_too_much_scatter_is_dropped_with_the_reason():
    from optcal.recording.plateau_average import average_plateau

    settings = recording_settings(leg_setup())
    t = np.arange(0, 4, 0.01)
    limb = clean_stream(t, np.zeros((t.size, 6)))
    R = np.broadcast_to(np.eye(3).ravel(), (t.size, 9))
    calm = np.c_[1e-4 * RNG.normal(size=(t.size, 3)), R]
    shaky = np.c_[2e-3 * RNG.normal(size=(t.size, 3)), R]  # 2 mm: above 3 sigma = 0.45 mm
    ok = average_plateau((0, 4), (0.5, 3.5), limb, clean_stream(t, calm), None, 0.0, settings)
    assert ok.kept and ok.n_measurer == 301 and np.all(ok.position_std_m < 2e-4)
    bad = average_plateau((0, 4), (0.5, 3.5), limb, clean_stream(t, shaky), None, 0.0, settings)
    assert bad.dropped.startswith("too much scatter: position std") and "max_scatter_position_mm = 0.45" in bad.dropped
    few = average_plateau((0, 4), (0.5, 0.6), limb, clean_stream(t, calm), None, 0.0, settings)
    assert few.dropped == "too few samples: 11 of the measurer, 11 of the limb (min_samples = 20)"
