"""``optcal extract`` with a motion-capture measurer: markers on the tool body, one topic each.

A simulated session (``tests/recording_session.py``) through the examples'
first 8 planned poses, measured as the positions of 3 markers at 100 Hz (the
setup's position noise per axis, the measurer's clock 0.4 s ahead, dropped,
frozen, duplicated and out-of-order samples, a tracking-loss gap), written with
rosbags' own writer: marker 1 as a rigid body's PoseStamped, markers 2 and 3 as
PointStamped; marker 2 hidden through one dwell. Every planned pose must be
found, each averaged marker lie within 4 σ/√n of the truth, the hidden one
left empty, the offset within 5 ms, and calibrate on the extracted file (with
the setup's ``[markers]``) recover the joint offsets within 4σ. The same
session as CSV logs (one per marker) extracts the same.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

import optcal
from optcal.app.cli import main
from optcal.app.setup_loading import parse_setup
from optcal.files.measurement_file import read_poses
from optcal.synthetic.simulation import load_truth, true_poses
from tests.helpers import leg_raw
from tests.recording_session import recording_table, simulate_session, write_bag
from tests.test_extract import _toml

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
N_POSES = 6
MARKERS_MM = np.array([[0.0, 0.0, 50.0], [60.0, 0.0, 40.0], [0.0, 70.0, 30.0]])  # on the tool body, tool frame
HIDDEN_POSE = 4  # marker 2 is hidden through this pose's dwell (index into the plan)
MARKERS_TABLE = {"xyz_mm": {str(k + 1): m.tolist() for k, m in enumerate(MARKERS_MM)}, "prior_std_mm": 0.0}


def _setup(recording: dict):
    return parse_setup(leg_raw(recording=recording, markers=MARKERS_TABLE), "<test setup>")


@pytest.fixture(scope="module")
def mocap(tmp_path_factory):
    base = _setup({})
    plan = read_poses(EXAMPLES / "plan.csv", base.chain.joint_names).subset(np.arange(N_POSES))
    truth = load_truth(EXAMPLES / "truth.toml", base)
    s = simulate_session(
        base, truth, plan.q_rad, measurer="markers", marker_xyz_m=MARKERS_MM / 1e3, limb_hz=200.0, dwell_s=1.2, seed=7
    )
    a, b = s.dwell_s[HIDDEN_POSE] + s.offset_s
    s.meas_p[(s.meas_t > a - 0.2) & (s.meas_t < b + 0.2), 1] = np.nan  # hidden (not published)
    bag = write_bag(s, tmp_path_factory.mktemp("mocap") / "session", pose_markers=(0,))
    setup = _setup(recording_table(s))
    return setup, truth, plan, s, bag, optcal.extract(setup, bag, plan=plan)


def test_every_pose_is_found_each_marker_within_its_noise_and_the_hidden_one_left_empty(mocap):
    setup, truth, plan, _, _, job = mocap
    ex, m = job.extraction, job.measurements
    assert job.to_json()["plan"]["found"] == list(plan.labels) and len(ex.kept) == N_POSES
    assert m.marker_labels == ("1", "2", "3") and not m.has_orientation
    T = true_poses(setup, plan.q_rad, truth)
    p_true = T[:, None, :3, 3] + np.einsum("nij,kj->nki", T[:, :3, :3], MARKERS_MM / 1e3)
    n = np.array([p.n_markers for p in ex.kept], dtype=float)  # (P, K) samples per marker
    seen = np.isfinite(m.p_markers_m).all(axis=2)
    assert not seen[HIDDEN_POSE, 1] and seen.sum() == 3 * N_POSES - 1
    assert n[HIDDEN_POSE, 1] < ex.settings.min_samples  # hidden through the plateau: left out
    z = (m.p_markers_m - p_true)[seen] / (setup.noise.sigma_position_m / np.sqrt(n[seen]))[:, None]
    assert np.abs(z).max() < 4.0  # 3 N - 1 errors over sigma / sqrt(n)
    lo, hi = chi2.ppf([5e-4, 1 - 5e-4], z.size) / z.size
    assert lo < np.mean(z**2) < hi  # chi2(3 N - 1) / (3 N - 1) within its 99.9 % interval
    assert abs(ex.clock.offset_s - 0.4) < 0.005 and ex.clock.refined is not None
    doc = job.to_json()
    hidden = doc["plateaus"][HIDDEN_POSE]
    assert hidden["markers_mm"]["2"] is None and hidden["scatter"]["markers_mm"]["2"] is None
    np.testing.assert_allclose(hidden["scatter"]["markers_mm"]["1"], 0.15, rtol=0.25)
    assert [s["role"] for s in doc["streams"]] == ["limb", "marker 1", "marker 2", "marker 3"]
    assert doc["streams"][1]["type"] == "geometry_msgs/msg/PoseStamped"
    assert doc["streams"][2]["type"] == "geometry_msgs/msg/PointStamped"
    assert doc["repeatability"]["orientation_deg"] == [] and doc["repeatability"]["averaged_pose_deg"] is None


def test_calibrate_on_the_extracted_markers_recovers_the_offsets_within_4_sigma(mocap, tmp_path, capsys):
    setup, truth, _, s, bag, _ = mocap
    setup_file = tmp_path / "setup.toml"
    setup_file.write_text(_toml(leg_raw(recording=recording_table(s), markers=MARKERS_TABLE)))
    assert main(["extract", "--setup", str(setup_file), "--recording", str(bag), "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "marker 2: /mocap/marker_2 (geometry_msgs/msg/PointStamped)" in text and "(positions only)" in text
    header = (tmp_path / "measurements.csv").read_text().splitlines()[0].split(",")
    assert header[-9:] == ["x1", "y1", "z1", "x2", "y2", "z2", "x3", "y3", "z3"] and "a" not in header
    cal = optcal.calibrate(setup, tmp_path / "measurements.csv", noise_from_data=True)
    assert cal.converged
    r = cal.result
    for k, joint in enumerate(setup.chain.joint_names):
        if joint in ("q1", "q6"):  # the datum holds them (DOMAIN.md)
            continue
        name = f"offset.{joint}"
        assert abs(r.value(name) - truth.offsets_rad[k]) < 4 * r.std_of(name), name


def _cli_error(tmp_path, capsys, recording: dict, bag) -> str:
    setup_file = tmp_path / "setup.toml"
    setup_file.write_text(_toml(leg_raw(recording=recording, markers=MARKERS_TABLE)))
    out = tmp_path / "out"
    code = main(["extract", "--setup", str(setup_file), "--recording", str(bag), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists() and err.count("\n") == 1 and "Traceback" not in err
    return err


def test_a_marker_topic_not_recorded_and_two_measurer_kinds_are_refused(mocap, tmp_path, capsys):
    bag = mocap[4]
    table = recording_table(mocap[3])
    err = _cli_error(tmp_path, capsys, {**table, "measurer_markers": {"1": "/mocap/marker_1", "4": "/mocap/marker_4"}}, bag)
    assert "[recording] measurer_markers.4 = '/mocap/marker_4' is not in" in err
    assert "/mocap/marker_1 (geometry_msgs/msg/PoseStamped" in err and "/mocap/marker_3 (geometry_msgs/msg/PointStamped" in err
    err = _cli_error(tmp_path, capsys, {**table, "measurer_pose": "/mocap/marker_1"}, bag)
    assert "sets measurer_pose and measurer_markers" in err and "keep one" in err
    err = _cli_error(tmp_path, capsys, {**table, "measurer_markers": {"x": "/mocap/marker_1"}}, bag)
    assert "measurer_markers: 'x' is not a marker number" in err
    err = _cli_error(tmp_path, capsys, {**table, "measurer_markers": {"1": "/leg/joint_states"}, "limb_joint_states": "/leg/joint_states"}, bag)
    assert "names one topic for two streams" in err


def test_marker_csv_logs_extract_as_the_bag_does(mocap, tmp_path):
    setup, _, plan, s, _, job = mocap
    np.savetxt(tmp_path / "leg.csv", np.c_[s.limb_t, np.rad2deg(s.limb_q)], delimiter=",", comments="",
               header=",".join(["time", *s.limb_names]), fmt="%.17g")
    logs = [tmp_path / "leg.csv"]
    for k in range(s.meas_p.shape[1]):
        seen = np.isfinite(s.meas_p[:, k]).all(axis=1)  # a hidden marker: no row
        logs.append(tmp_path / f"marker_{k + 1}.csv")
        np.savetxt(logs[-1], np.c_[s.meas_t[seen], 1e3 * s.meas_p[seen, k]], delimiter=";", comments="",
                   header="Time;X;Y;Z", fmt="%.17g")
    table = {"limb_joint_states": "leg.csv", "measurer_markers": {str(k): f"marker_{k}.csv" for k in (1, 2, 3)}}
    ex, ref = optcal.extract(_setup(table), logs, plan=plan).extraction, job.extraction
    assert abs(ex.clock.offset_s - ref.clock.offset_s) < 0.2 * ref.clock.std_s
    m, mr = ex.measurements(), ref.measurements()
    np.testing.assert_array_equal(np.isnan(m.p_markers_m), np.isnan(mr.p_markers_m))
    n = np.array([p.n_markers for p in ref.kept])[..., None]  # an edge sample in or out: 1/n of the noise
    close = np.abs(m.p_markers_m - mr.p_markers_m) < 8 * setup.noise.sigma_position_m / np.maximum(n, 1)
    assert np.all(close | np.isnan(mr.p_markers_m))
    # one marker is the measured point: x, y, z (calibrate's one-point format), position only
    one = optcal.extract(_setup({**table, "measurer_markers": {"1": "marker_1.csv"}}), logs[:2], plan=plan)
    single = one.measurements
    assert single.p_markers_m is None and not single.has_orientation and single.marker_labels == ()
    close = np.abs(single.T_world_tool[:, :3, 3] - mr.p_markers_m[:, 0]) < 8 * setup.noise.sigma_position_m / n[:, 0]
    assert close.all()
    assert one.files()["measurements.csv"].splitlines()[0].endswith(",q6,x,y,z")
