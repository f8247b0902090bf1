"""Validation on independent poses and the ISO 9283 figures (issue 27)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import optcal
from optcal.app.cli import main
from optcal.errors import DataError, SetupError
from optcal.files.measurement_file import PoseSet, measurements_text
from optcal.kinematics.rigid_motion import exp_so3, frame_error
from optcal.results.calibration_file import calibrated_model, encoder_words
from optcal.results.iso9283 import CycleGroups, cycle_groups, iso9283
from optcal.results.validation import SCHEMA
from optcal.synthetic.simulation import simulate_measurements, true_poses
from tests.helpers import EXAMPLE, leg_raw, leg_setup, random_poses, truth_away

SHIFT_M, SHIFT_RAD = np.array([0.004, -0.003, 0.002]), np.array([0.003, -0.004, 0.002])


def _remounted(n_fit: int = 40, n_val: int = 40, seed: int = 1, **tables):
    """Session 1 calibrated; session 2 on other poses with the base re-mounted (5.4 mm, 0.31 deg)."""
    setup = leg_setup(**tables)
    truth = truth_away(setup, mm=4.0, deg=0.5)
    cal = optcal.calibrate(setup, simulate_measurements(setup, random_poses(setup, n_fit, seed=seed), truth, seed=seed + 1))
    day2 = dataclasses.replace(truth, T_world_base=truth.T_world_base @ frame_error(SHIFT_M, SHIFT_RAD))
    poses = random_poses(setup, n_val, seed=seed + 2)
    return setup, truth, day2, cal, simulate_measurements(setup, poses, day2, seed=seed + 3)


def test_validation_of_a_remounted_second_session():
    """Re-registered: at the noise floor, the base found where it moved; as is: the base shift's
    error; before: the nominal robot's error, far above both."""
    setup, truth, day2, cal, measured = _remounted()
    v = optcal.validate(setup, cal, measured).result
    rr, as_is, before = (v.case(k) for k in ("calibrated_reregistered", "calibrated_as_is", "nominal_reregistered"))
    rms = lambda a: float(np.sqrt(np.mean(a**2)))  # noqa: E731
    assert rr.converged and before.converged
    assert rr.frames_determined(v.sigma_position_mm, v.sigma_orientation_deg) and as_is.frame_std is None
    # 40 poses, 12 frame parameters of 240 rows: the floor's expected rms is 0.97 sigma*sqrt(3)
    assert 0.75 < rms(rr.errors.position_mm) / v.noise_floor_mm < 1.2
    assert 0.75 < rms(rr.errors.orientation_deg) / v.noise_floor_deg < 1.2
    (prefix, mm, deg), = rr.shift
    assert prefix == "base"
    assert mm == pytest.approx(1000 * np.linalg.norm(SHIFT_M), abs=0.15)
    assert deg == pytest.approx(np.rad2deg(np.linalg.norm(SHIFT_RAD)), abs=0.01)
    # as is: each pose's error is what the move of the base does to it (noise-free difference)
    moved = true_poses(setup, measured.q_rad, day2)[:, :3, 3] - true_poses(setup, measured.q_rad, truth)[:, :3, 3]
    np.testing.assert_allclose(as_is.errors.position_mm, 1000 * np.linalg.norm(moved, axis=1), atol=0.6)
    assert as_is.errors.position_mm.min() > 10 * v.noise_floor_mm
    assert rms(before.errors.position_mm) > max(30 * v.noise_floor_mm, rms(as_is.errors.position_mm))


def test_the_before_is_the_nominal_robot_fitted_on_the_validation_poses():
    """The "before" equals calibrate's own fit of the same poses with every offset fixed at 0."""
    setup, _, _, cal, measured = _remounted(n_val=25)
    before = optcal.validate(setup, cal, measured).result.case("nominal_reregistered")
    fixed = leg_setup(offsets={"prior_std_deg": {f"q{k}": 0.0 for k in range(1, 7)}})
    direct = optcal.calibrate(fixed, measured).result
    np.testing.assert_allclose(before.errors.position_mm, direct.after.position_mm, atol=1e-6)
    np.testing.assert_allclose(before.errors.orientation_deg, direct.after.orientation_deg, atol=1e-7)


def test_the_calibration_read_back_is_the_result():
    setup, _, _, cal, _ = _remounted(n_val=3)
    r = cal.result
    model = calibrated_model(setup, json.loads(json.dumps(cal.to_json())))
    robot = np.flatnonzero(model.robot_mask)
    np.testing.assert_allclose(model.x[robot], r.x[robot], rtol=1e-14, atol=1e-16)
    est = np.flatnonzero(np.isfinite(r.std) & (r.std > 0))
    np.testing.assert_allclose(model.covariance[np.ix_(est, est)], r.covariance[np.ix_(est, est)], rtol=1e-9, atol=1e-22)
    T_wb, T_ft = r.frames()
    np.testing.assert_allclose(model.T_world_base, T_wb, atol=1e-12)
    np.testing.assert_allclose(model.T_foot_tool, T_ft, atol=1e-12)
    other = dict(cal.to_json(), robot={**cal.to_json()["robot"], "tip_link": "hand"})
    with pytest.raises(DataError, match="calibrates another limb than the setup's"):
        calibrated_model(setup, other)


def _rot_z_deg(deg: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.array([0.0, 0.0, np.deg2rad(deg)]))
    return T


def test_iso9283_figures_against_a_hand_computation():
    """Two poses, three cycles (mm, deg), worked by hand:

    P1 commanded (0, 0, 0), attained (1, 0, 0), (3, 0, 0), (2, 3, 0), rotated 1, 2, 3 deg about z:
      barycentre (2, 1, 0): AP = sqrt(5) = 2.2360680, AP_c = 2 deg;
      l = sqrt2, sqrt2, 2: l̄ = 1.6094757, S_l = 0.3382040, RP = l̄ + 3 S_l = 2.6240876; RP_c = 3 * 1 = 3 deg.
    P2 commanded (10, 0, 0), attained (11, 0, 0), (12, 0, 0), (13, 0, 0): AP = 2, l̄ = 2/3,
      S_l = sqrt(1/3) = 0.5773503, RP = 2.3987175.
    P1-P2: D_c = 10, D = 10, 9, sqrt(130): D̄ = 10.1339181, AD = 0.1339181, RD = 3 S_D = 3.6193933.
    """
    T = []
    for x, y, deg in ((1, 0, 1), (3, 0, 2), (2, 3, 3)):
        t = _rot_z_deg(deg)
        t[:3, 3] = [x / 1000, y / 1000, 0]
        T.append(t)
    for x in (11, 12, 13):
        t = np.eye(4)
        t[0, 3] = x / 1000
        T.append(t)
    commanded = np.stack([np.eye(4), np.eye(4)])
    commanded[1, 0, 3] = 0.010
    groups = CycleGroups(("P1", "P2"), np.array([0, 0, 0, 1, 1, 1]), np.array([0, 1, 2, 0, 1, 2]))
    iso = iso9283(np.stack(T), commanded, groups)
    p1, p2 = iso.poses
    assert p1.AP_mm == pytest.approx(2.2360680, abs=1e-7)
    np.testing.assert_allclose(p1.AP_xyz_mm, [2, 1, 0], atol=1e-12)
    np.testing.assert_allclose(p1.AP_abc_deg, [0, 0, 2], atol=1e-12)
    assert (p1.l_mean_mm, p1.S_l_mm, p1.RP_mm) == pytest.approx((1.6094757, 0.3382040, 2.6240876), abs=1e-7)
    np.testing.assert_allclose(p1.RP_abc_deg, [0, 0, 3], atol=1e-12)
    assert (p2.AP_mm, p2.S_l_mm, p2.RP_mm) == pytest.approx((2.0, 0.5773503, 2.3987175), abs=1e-7)
    (d,) = iso.distances
    assert (d.pose_a, d.pose_b, d.n_cycles) == ("P1", "P2", 3)
    assert (d.D_commanded_mm, d.D_mean_mm, d.AD_mm, d.RD_mm) == pytest.approx(
        (10.0, 10.1339181, 0.1339181, 3.6193933), abs=1e-7
    )
    assert iso.to_json()["max_RP_mm"] == pytest.approx(2.6240876, abs=1e-7)


def test_cycles_from_a_cycle_column_or_repeated_labels():
    q = np.zeros((6, 6))
    by_label = PoseSet(tuple(f"q{k}" for k in range(1, 7)), q, labels=("P1", "P2", "P3", "P1", "P2", "P3"))
    g = cycle_groups(by_label)
    assert g.labels == ("P1", "P2", "P3") and list(g.cycle_index) == [0, 0, 0, 1, 1, 1]
    by_column = dataclasses.replace(by_label, labels=tuple("123456"), extra={"cycle": ["a"] * 3 + ["b"] * 3})
    g = cycle_groups(by_column)
    assert g.labels == ("P1", "P2", "P3") and list(g.pose_index) == [0, 1, 2, 0, 1, 2]
    assert cycle_groups(dataclasses.replace(by_label, labels=tuple("123456"))) is None
    uneven = dataclasses.replace(by_column, extra={"cycle": ["a"] * 4 + ["b"] * 2})
    with pytest.raises(DataError, match="every cycle must measure the same poses in order"):
        cycle_groups(uneven)
    twice = dataclasses.replace(by_label, extra={"cycle": ["a"] * 6})
    with pytest.raises(DataError, match="pose P1 is measured twice in one cycle"):
        cycle_groups(twice)


def test_iso9283_in_validation_before_and_after():
    """Five poses in ten cycles: after calibration AP is at the noise's reach, before it is the nominal
    model's error; RP is the robot's (the same for every model), about 3.6 sigma for 3-D Gaussian noise."""
    setup, _truth, day2, cal, _ = _remounted(n_val=3)
    five = random_poses(setup, 5, seed=9)
    labels = tuple(f"P{k + 1}" for k in range(5)) * 10
    cycles = PoseSet(five.joint_names, np.tile(five.q_rad, (10, 1)), labels=labels)
    v = optcal.validate(setup, cal, simulate_measurements(setup, cycles, day2, seed=12)).result
    after, before = v.case("calibrated_reregistered").iso, v.case("nominal_reregistered").iso
    sigma = v.sigma_position_mm
    assert max(p.AP_mm for p in after.poses) < 3 * sigma
    assert min(p.AP_mm for p in before.poses) > 10 * max(p.AP_mm for p in after.poses)
    rp = np.array([p.RP_mm for p in after.poses])
    np.testing.assert_allclose(rp, [p.RP_mm for p in before.poses], rtol=1e-12)
    assert 2.3 * sigma < rp.mean() < 4.8 * sigma
    assert len(after.distances) == 10


def test_the_validate_command(tmp_path):
    _setup, _, _, cal, measured = _remounted(n_val=12)
    cal.write(tmp_path / "cal")
    data = tmp_path / "day2.csv"
    data.write_text(measurements_text(measured))
    out = tmp_path / "val"
    assert main(["validate", "--setup", str(EXAMPLE), "--calibration", str(tmp_path / "cal"), "--data", str(data), "--out", str(out)]) == 0
    doc = json.loads((out / "validation.json").read_text())
    assert doc["schema"] == SCHEMA and doc["n_poses"] == 12 and doc["encoder_side"] == "link"
    assert set(doc["cases"]) == {"calibrated_as_is", "calibrated_reregistered", "nominal_reregistered"}
    assert set(doc["cases"]["calibrated_as_is"]["position_mm"]) == {"mean", "rms", "max", "p95"}
    assert len(doc["per_pose"]["calibrated_as_is"]["position_mm"]) == 12
    assert main(["validate", "--setup", str(EXAMPLE), "--calibration", str(tmp_path / "cal"), "--data", str(data), "--report"]) == 2
    assert main(["validate", "--setup", str(EXAMPLE), "--calibration", str(tmp_path / "nothing"), "--data", str(data)]) == 2


def test_encoder_side_is_recorded_and_checked():
    setup = leg_setup(measurements={"encoder_side": "motor"})
    assert setup.measurements.encoder_side == "motor"
    cal = optcal.calibrate(setup, simulate_measurements(setup, random_poses(setup, 20), truth_away(setup), seed=1))
    doc = cal.to_json()
    assert doc["encoders"]["side"] == "motor" and "not modelled" in doc["encoders"]["compliance_term"]
    comp = leg_setup(measurements={"encoder_side": "motor"}, model={"compliance": True})
    assert "series elasticity between motor and link" in encoder_words(comp)["compliance_term"]
    assert calibrated_model(setup, doc).encoder_side == "motor"
    with pytest.raises(SetupError, match=r"encoder_side = 'both' is not valid; valid: 'link', 'motor'"):
        optcal.parse_setup(leg_raw(measurements={"encoder_side": "both"}))


def test_the_validation_report(tmp_path):
    """report.html: the before/after table and the per-pose figures; with cycles the ISO 9283 tables."""
    from optcal.reports.html_page import PNG_SIGNATURE

    setup, _, day2, cal, _ = _remounted(n_val=3)
    five = random_poses(setup, 3, seed=9)
    cycles = PoseSet(five.joint_names, np.tile(five.q_rad, (4, 1)), labels=("P1", "P2", "P3") * 4)
    job = optcal.validate(setup, cal, simulate_measurements(setup, cycles, day2, seed=5))
    page = job.report(tmp_path / "val")
    text = page.read_text()
    for words in ("Before and after", "calibrated, re-registered", "noise floor", "ISO 9283", "AP after [mm]", "P1–P2"):
        assert words in text, words
    for name in ("validation_position", "validation_orientation"):
        assert (tmp_path / "val" / "figures" / f"{name}.png").read_bytes().startswith(PNG_SIGNATURE)
    assert (tmp_path / "val" / "validation.json").exists()


def test_position_only_validation():
    """Without orientations: position errors only, the tool's rotation held by the datum, ISO without angles."""
    setup, _, day2, cal, _ = _remounted(n_val=3)
    poses = random_poses(setup, 4, seed=21)
    cycles = PoseSet(poses.joint_names, np.tile(poses.q_rad, (5, 1)), labels=("A", "B", "C", "D") * 5)
    measured = simulate_measurements(setup, cycles, day2, seed=22, orientation=False)
    v = optcal.validate(setup, cal, measured).result
    doc = v.to_json()
    assert doc["orientation_measured"] is False and doc["noise_floor"]["orientation_deg"] is None
    rr = v.case("calibrated_reregistered")
    assert rr.errors.orientation_deg is None and doc["cases"]["calibrated_reregistered"]["orientation_deg"] is None
    assert rr.iso.poses[0].AP_abc_deg is None and rr.iso.to_json()["poses"][0]["RP_a_deg"] is None
    assert np.sqrt(np.mean(rr.errors.position_mm**2)) < 2 * v.noise_floor_mm


def test_a_calibration_of_two_sessions_validates_one_mounting():
    setup, truth, day2, _, measured = _remounted(n_val=10)
    poses = random_poses(setup, 40, seed=31)
    poses = dataclasses.replace(poses, extra={"session": ["a"] * 20 + ["b"] * 20})
    two = dataclasses.replace(truth, session_frames={"a": (truth.T_world_base, truth.T_foot_tool), "b": (day2.T_world_base, truth.T_foot_tool)})
    cal = optcal.calibrate(setup, simulate_measurements(setup, poses, two, seed=32))
    with pytest.raises(optcal.ArgumentError, match="session is needed: the calibration's sessions are a, b"):
        optcal.validate(setup, cal, measured)
    v = optcal.validate(setup, cal, measured, session="b").result  # day 2 is mounted as session b was
    assert np.sqrt(np.mean(v.case("calibrated_as_is").errors.position_mm ** 2)) < 2 * v.noise_floor_mm
