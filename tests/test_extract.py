"""``optcal extract`` on simulated lab sessions written with rosbags' own writers.

A session moves between planned poses (minimum-jerk, within the joint speed
limits), settles and dwells; limb joints at 500 Hz, the measured pose at
100 Hz (or the iiwa's joints at 1 kHz) with the setup's noise, the measurer's
clock 0.4 s ahead, dropped, frozen, duplicated and out-of-order samples and a
tracking-loss gap (``tests/recording_session.py``). Every planned pose must
be found, each averaged pose lie within its noise of the truth, the offset
within 5 ms, and calibrate on the extracted file recover the offsets within 4σ.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

import optcal
from optcal.app.cli import main
from optcal.app.setup_loading import parse_setup
from optcal.files.measurement_file import PoseSet, read_poses
from optcal.kinematics.forward_kinematics import fk_jacobian
from optcal.kinematics.rigid_motion import log_so3
from optcal.synthetic.simulation import load_truth, true_poses
from tests.helpers import leg_raw
from tests.recording_session import recording_table, simulate_session, write_bag, write_csv_logs

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
N_POSES = 8


def _setup(recording: dict, **tables):
    return parse_setup(leg_raw(recording=recording, **tables), "<test setup>")


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """The examples' first 8 planned poses measured as a pose stream at 100 Hz, in an mcap bag."""
    base = _setup({})
    plan = read_poses(EXAMPLES / "plan.csv", base.chain.joint_names).subset(np.arange(N_POSES))
    truth = load_truth(EXAMPLES / "truth.toml", base)
    session = simulate_session(base, truth, plan.q_rad, measurer_hz=100.0, seed=1)
    bag = write_bag(session, tmp_path_factory.mktemp("lab") / "session")
    setup = _setup(recording_table(session))
    job = optcal.extract(setup, bag, plan=plan)
    return setup, truth, plan, session, bag, job


def test_every_planned_pose_is_found_and_each_average_lies_within_its_noise_of_the_truth(lab):
    setup, truth, plan, session, _, job = lab
    ex = job.extraction
    doc = job.to_json()
    assert doc["plan"]["found"] == list(plan.labels) and doc["plan"]["missing"] == [] and doc["plan"]["far"] == []
    m = job.measurements
    assert m.labels == plan.labels and m.extra["session"] == ["session"] * N_POSES
    T_true = true_poses(setup, plan.q_rad, truth)
    n = np.array([p.n_measurer for p in ex.kept])
    noise = setup.noise
    z_pos = (m.T_world_tool[:, :3, 3] - T_true[:, :3, 3]) / (noise.sigma_position_m / np.sqrt(n))[:, None]
    z_ori = log_so3(np.swapaxes(T_true[:, :3, :3], 1, 2) @ m.T_world_tool[:, :3, :3]) / (
        noise.sigma_orientation_rad / np.sqrt(n)
    )[:, None]
    z = np.r_[z_pos.ravel(), z_ori.ravel()]  # 48 errors over sigma / sqrt(n)
    assert np.abs(z).max() < 4.0  # 3 sigma per axis holds for about 90 % of 48 draws: 4 for all of them
    assert 0.42 < np.mean(z**2) < 1.78  # chi2(48) / 48 within its 99.9 % interval
    np.testing.assert_allclose(m.q_rad, plan.q_rad, atol=np.deg2rad(0.005))  # encoder noise averaged
    # the clock offset within 5 ms, its std honest
    assert abs(ex.clock.offset_s - 0.4) < 0.005
    assert abs(ex.clock.offset_s - 0.4) < 5 * ex.clock.std_s
    assert doc["clock_offset"]["coarse"]["offset_s"] != ex.clock.offset_s
    # the faults, each counted
    faults = doc["streams"][1]["faults"]
    assert faults["duplicates"] == 5 and faults["out_of_order"] >= 5
    f0, f1 = session.frozen
    assert faults["frozen"] == f1 - f0 - 1  # the run's repeats, its first sample kept
    assert len(doc["streams"][1]["gaps"]) == 2  # the tracking loss and the frozen run removed
    rep = doc["repeatability"]
    np.testing.assert_allclose(rep["position_mm"], 0.15, rtol=0.1)
    np.testing.assert_allclose(rep["orientation_deg"], 0.01, rtol=0.1)


def test_a_planned_pose_not_measured_is_listed_missing_and_the_inputs_carry_their_sha256(lab):
    import hashlib

    setup, _, _, _, bag, _ = lab
    bigger = read_poses(EXAMPLES / "plan.csv", setup.chain.joint_names).subset(np.arange(N_POSES + 2))
    doc = optcal.extract(setup, bag, plan=bigger).to_json()
    assert doc["plan"]["missing"] == [str(N_POSES + 1), str(N_POSES + 2)] and len(doc["plan"]["found"]) == N_POSES
    files = {Path(f["path"]).name: f["sha256"] for f in doc["inputs"]}
    mcap = next(bag.glob("*.mcap"))
    assert files[mcap.name] == hashlib.sha256(mcap.read_bytes()).hexdigest() and "metadata.yaml" in files


def test_calibrate_on_the_extracted_file_recovers_the_offsets_within_4_sigma(lab, tmp_path):
    setup, truth, _, _, _, job = lab
    job.write(tmp_path)
    cal = optcal.calibrate(setup, tmp_path / "measurements.csv", noise_from_data=True)
    assert cal.converged
    r = cal.result
    for k, joint in enumerate(setup.chain.joint_names):
        name = f"offset.{joint}"
        if joint in ("q1", "q6"):  # the datum holds them (DOMAIN.md)
            continue
        assert abs(r.value(name) - truth.offsets_rad[k]) < 4 * r.std_of(name), name
    # score and next read a measurement file as calibrate does: the same reader, the setup's format
    back = read_poses(tmp_path / "measurements.csv", setup.chain.joint_names, True, fmt=setup.measurements)
    assert back.n_poses == N_POSES and back.has_orientation and back.labels == job.measurements.labels


def test_the_cli_writes_measurements_calibrate_reads_and_a_report(lab, tmp_path, capsys):
    setup_raw = leg_raw(recording=recording_table(lab[3]))
    setup_file = tmp_path / "setup.toml"
    setup_file.write_text(_toml(setup_raw))
    plan_dir = tmp_path / "plan"
    plan_dir.mkdir()
    (plan_dir / "plan.csv").write_text("\n".join((EXAMPLES / "plan.csv").read_text().splitlines()[: N_POSES + 1]) + "\n")
    out = tmp_path / "out"
    code = main(["extract", "--setup", str(setup_file), "--recording", str(lab[4]), "--plan", str(plan_dir), "--out", str(out), "--report"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert f"{N_POSES} of {N_POSES} planned rows found" in text
    offset_s = float(re.search(r"clock offset \(measurer - limb\): ([0-9.]+) s", text).group(1))
    assert abs(offset_s - 0.4) < 0.005  # the simulated offset, within 5 ms
    assert {p.name for p in out.iterdir()} >= {"measurements.csv", "extract.json", "report.html", "figures"}
    assert (out / "figures" / "timeline.png").read_bytes().startswith(b"\x89PNG")
    assert main(["calibrate", "--setup", str(setup_file), "--data", str(out / "measurements.csv"), "--out", str(tmp_path / "cal")]) == 0


def _toml(raw: dict) -> str:
    """A setup dict as TOML (tables of numbers, strings, lists and inline tables: what setups hold)."""

    def value(v):
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = [f"{k} = {value(v)}" for k, v in raw.items() if not isinstance(v, dict)]
    for k, v in raw.items():
        if isinstance(v, dict):
            lines += [f"[{k}]", *(f"{kk} = {value(x)}" for kk, x in v.items())]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """Four planned poses without faults, and their extraction from an mcap bag (the reference)."""
    base = _setup({})
    plan = read_poses(EXAMPLES / "plan.csv", base.chain.joint_names).subset(np.arange(3, 7))
    truth = load_truth(EXAMPLES / "truth.toml", base)
    s = simulate_session(base, truth, plan.q_rad, limb_hz=200.0, measurer_hz=100.0, dwell_s=1.2, faults=False, seed=2)
    setup = _setup(recording_table(s))
    folder = tmp_path_factory.mktemp("small")
    return s, setup, folder, optcal.extract(setup, write_bag(s, folder / "mcap")).extraction


def test_the_same_session_in_sqlite3_and_ros1_bags_and_in_csv_logs_extracts_the_same(small):
    s, setup, folder, ref = small
    for storage in ("sqlite3", "ros1"):
        bag = write_bag(s, folder / ("session.bag" if storage == "ros1" else storage), storage)
        ex = optcal.extract(setup, bag).extraction
        np.testing.assert_array_equal(ex.measurements().T_world_tool, ref.measurements().T_world_tool)
        np.testing.assert_array_equal(ex.measurements().q_rad, ref.measurements().q_rad)
    logs = write_csv_logs(s, folder / "logs")
    csv_setup = _setup({"limb_joint_states": "leg.csv", "measurer_pose": "tool.csv"})
    _same_within_an_edge_sample(optcal.extract(csv_setup, logs).extraction, ref)


def test_a_tf_chain_gives_the_same_measurements_as_the_pose_it_composes(small):
    s, _, folder, ref = small
    bag = write_bag(s, folder / "tf", as_tf=True)
    _same_within_an_edge_sample(optcal.extract(_setup(recording_table(s, as_tf=True)), bag).extraction, ref)


def _same_within_an_edge_sample(ex, ref) -> None:
    """The same plateaus and offset; the averages equal but for the samples at a plateau's ends (a
    last-digit change of the refined offset can move one in or out at each end: 1/n of its noise)."""
    assert abs(ex.clock.offset_s - ref.clock.offset_s) < 0.2 * ref.clock.std_s
    for p, r in zip(ex.plateaus, ref.plateaus, strict=True):
        assert abs(p.n_measurer - r.n_measurer) <= 2 and abs(p.n_limb - r.n_limb) <= 2
    m, mr = ex.measurements(), ref.measurements()
    n = np.array([p.n_measurer for p in ref.kept])[:, None]
    sigma = ref.setup.noise.sigma_position_m
    assert np.all(np.abs(m.T_world_tool[:, :3, 3] - mr.T_world_tool[:, :3, 3]) < 8 * sigma / n)
    np.testing.assert_allclose(m.q_rad, mr.q_rad, atol=1e-6)


def test_iiwa_joint_states_at_1khz_give_the_pose_by_forward_kinematics_on_receive_stamps(tmp_path):
    base = _setup({})
    centre = np.deg2rad([28.0, 23.0, 28.0, 2.0, -43.0, 23.0])  # poses around it the iiwa follows on one branch
    rng = np.random.default_rng(0)
    q = centre + np.deg2rad(rng.uniform(-15, 15, (5, 6)))
    q[0] = centre
    q = np.clip(q, base.chain.lower_rad, base.chain.upper_rad)
    truth = load_truth(EXAMPLES / "truth.toml", base)
    s = simulate_session(base, truth, q, measurer="joints", measurer_hz=1000.0, dwell_s=1.2, seed=3)
    s = dataclasses.replace(s, limb_latency_s=0.002, measurer_latency_s=0.009)  # the measurer's data arrive later
    bag = write_bag(s, tmp_path / "bag")
    setup = _setup({**recording_table(s), "stamps": "receive"})
    job = optcal.extract(setup, bag, plan=PoseSet(base.chain.joint_names, q))
    ex = job.extraction
    assert abs(ex.clock.offset_s - 0.407) < 0.0005  # the offset of the receive times
    assert job.to_json()["plan"]["missing"] == []
    m = job.measurements
    T_true = true_poses(setup, q, truth)
    # each averaged pose within its noise: the joint noise through the iiwa's Jacobian
    a = np.array([np.mean(s.meas_a[np.abs(s.meas_t - 0.4 - np.mean(p.window_s)) < 0.3], axis=0) for p in ex.kept])
    T, J = fk_jacobian(setup.measurer, a)
    Jw = np.einsum("nij,njk->nik", T[:, :3, :3], J[:, :3])  # position rows in world axes
    sigma = 2e-5 * np.sqrt(np.einsum("nik,nik->ni", Jw, Jw)) / np.sqrt([[p.n_measurer] for p in ex.kept])
    z = (m.T_world_tool[:, :3, 3] - T_true[:, :3, 3]) / sigma
    assert np.abs(z).max() < 4.0 and 0.2 < np.mean(z**2) < 2.5  # chi2(15) / 15 within its 99.9 % interval
    # each plateau's scatter: the joint noise through the pose's Jacobian (finite differences there,
    # the analytic tip Jacobian here), within the sampling error of a std over ~800 samples
    per_sample = 2e-5 * np.sqrt(np.einsum("nik,nik->ni", Jw, Jw))
    np.testing.assert_allclose([p.position_std_m for p in ex.kept], per_sample, rtol=0.12)
    Jo = J[:, 3:]  # rotation rows in the tool's own axes
    np.testing.assert_allclose([p.orientation_std_rad for p in ex.kept], 2e-5 * np.sqrt(np.einsum("nik,nik->ni", Jo, Jo)), rtol=0.12)


# ---------------------------------------------------------------- bad input: exit 2, one line, nothing written


def _cli_error(tmp_path, capsys, recording: dict, recordings, **tables) -> str:
    setup_file = tmp_path / "setup.toml"
    setup_file.write_text(_toml(leg_raw(recording=recording, **tables)))
    out = tmp_path / "out"
    code = main(["extract", "--setup", str(setup_file), "--recording", *map(str, recordings), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_a_topic_or_joint_not_recorded_is_refused_naming_what_is(small, tmp_path, capsys):
    s, _, folder, _ = small
    bag = folder / "mcap"
    err = _cli_error(tmp_path, capsys, {"measurer_joint_states": "/lbr/joint_states"}, [bag])
    assert "[recording] measurer_joint_states = '/lbr/joint_states' is not in" in err
    assert "its topics: /leg/joint_states (sensor_msgs/msg/JointState," in err and "/mocap/tool_pose" in err
    err = _cli_error(tmp_path, capsys, {**recording_table(s), "limb_joint_names": {"q4": "knee"}}, [bag])
    assert "joint 'q4' of the limb is not in /leg/joint_states; recorded joints: q1, q2, q3, q4, q5, q6" in err
    assert 'limb_joint_names = { q4 = "recorded name" }' in err
    err = _cli_error(tmp_path, capsys, {"limb_joint_states": "/mocap/tool_pose", "measurer_pose": "/other"}, [bag])
    assert "topic /mocap/tool_pose is geometry_msgs/msg/PoseStamped; optcal reads it as sensor_msgs/msg/JointState" in err
    err = _cli_error(tmp_path, capsys, recording_table(s), [tmp_path / "missing.mcap"])
    assert "recording not found" in err


def test_no_plateau_and_a_limb_that_never_stops_are_refused_with_the_thresholds(small, tmp_path, capsys):
    s, _, folder, _ = small
    logs = write_csv_logs(s, folder / "logs_errors")
    table = {"limb_joint_states": "leg.csv", "measurer_pose": "tool.csv"}
    err = _cli_error(tmp_path, capsys, {**table, "still_position_mm": 0.05, "still_joint_deg": 0.13}, logs)
    assert "no plateau found" in err and "still_position_mm = 0.05" in err and "stillest window" in err
    moving = dataclasses.replace(s, limb_q=s.limb_q + 0.2 * np.sin(3 * s.limb_t)[:, None])
    err = _cli_error(tmp_path, capsys, table, write_csv_logs(moving, tmp_path / "moving"))
    assert "the limb never stops" in err and "still_joint_deg" in err and "stillest window" in err


def test_periodic_moves_make_an_ambiguous_clock_offset(tmp_path, capsys):
    base = _setup({})
    plan = read_poses(EXAMPLES / "plan.csv", base.chain.joint_names)
    back_and_forth = plan.q_rad[[3, 4] * 4]  # the same two moves again and again, every 4 s
    s = simulate_session(base, load_truth(EXAMPLES / "truth.toml", base), back_and_forth, limb_hz=100.0,
                         measurer_hz=50.0, dwell_s=1.2, speed_deg_s=400.0, faults=False)
    logs = write_csv_logs(s, tmp_path / "logs")
    err = _cli_error(tmp_path, capsys, {"limb_joint_states": "leg.csv", "measurer_pose": "tool.csv"}, logs)
    assert "ambiguous clock offset" in err and "clock_offset_s" in err
    # the lab that knows its offset says so
    setup = _setup({"limb_joint_states": "leg.csv", "measurer_pose": "tool.csv", "clock_offset_s": 0.4})
    ex = optcal.extract(setup, logs).extraction
    assert ex.clock.offset_s == 0.4 and ex.clock.given and len(ex.kept) == 8


@pytest.mark.parametrize("while_loaded", [False, True])
def test_loads_are_labelled_with_the_plan_rows_by_the_recorded_wrench(tmp_path, while_loaded):
    """A plan with loads (rows k and k.1 at one pose): the wrench stream splits the still pose in two and
    labels each part with its plan row; the wrench is written in [measurements] wrench_frame's axes.
    A wrench published only while loaded leaves the unloaded rows at zero."""
    base = _setup({})
    q = read_poses(EXAMPLES / "plan.csv", base.chain.joint_names).q_rad[[3, 3, 5, 5]]
    w_tool = np.array([[0] * 6, [40, 0, 0, 0, 0, 2], [0] * 6, [0, 0, -40, 1, 0, 0]], float)
    s = simulate_session(base, load_truth(EXAMPLES / "truth.toml", base), q, limb_hz=200.0, measurer_hz=100.0,
                         dwell_s=1.5, faults=False, wrench_poses=w_tool, seed=4)
    if while_loaded:
        on = np.zeros(s.wrench_t.size, bool)
        for (a, b), w in zip(s.dwell_s, w_tool, strict=True):
            on |= (s.wrench_t - 0.4 >= a) & (s.wrench_t - 0.4 <= b) & bool(np.any(w))
        s.wrench_t, s.wrench = s.wrench_t[on], s.wrench[on]
    bag = write_bag(s, tmp_path / "bag")
    setup = _setup(recording_table(s), measurements={"wrench_frame": "world"})
    T_true = true_poses(setup, q, load_truth(EXAMPLES / "truth.toml", base))
    w_world = np.array([np.r_[T[:3, :3] @ w[:3], T[:3, :3] @ w[3:]] for T, w in zip(T_true, w_tool, strict=True)])
    order = [1, 0, 3, 2]  # the plan lists the loaded row first: labels follow the wrench, not the order
    plan = PoseSet(base.chain.joint_names, q[order], labels=("1.1", "1", "2.1", "2"), wrench=w_world[order])
    job = optcal.extract(setup, bag, plan=plan)
    m = job.measurements
    assert m.labels == ("1.1", "1", "2.1", "2") and job.to_json()["plan"]["missing"] == []
    np.testing.assert_allclose(m.wrench, w_world[order], atol=0.3)  # the recorded wrench, turned into world axes
    path = tmp_path / "out"
    job.write(path)
    back = read_poses(path / "measurements.csv", base.chain.joint_names, True, fmt=setup.measurements)
    np.testing.assert_allclose(back.wrench, m.wrench, rtol=1e-12)


def test_the_extract_help_has_a_description_an_example_and_the_exit_codes(capsys):
    assert main(["extract", "--help"]) == 0
    out = capsys.readouterr().out
    assert "example:" in out and "optcal extract --setup" in out.split("example:")[1]
    assert "exit codes:" in out and "2  bad input" in out and "--recording" in out and "--plan" in out
