"""optcal rehearse (issue 26): the MuJoCo model against optcal's own kinematics and clearance, the drive, the
verdict, the contact a refused session makes, the loads' statics, and the recording read back with rosbags."""

from __future__ import annotations

import dataclasses
import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from optcal.app.cli import main
from optcal.app.rehearse_job import rehearse, rehearse_plan_folder
from optcal.app.session_check_job import check_session
from optcal.app.setup_loading import load_setup
from optcal.errors import ArgumentError, DataError
from optcal.files.units import quaternion_to_matrix
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import log_so3
from optcal.models import PAPER_OFFSETS_DEG
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.rehearsal.cdr_template import CdrTemplate
from optcal.planners.rehearsal.physics_model import build_physics_model
from optcal.planners.rehearsal.planned_session import Segment, read_planned_session
from optcal.planners.rehearsal.rehearsal_settings import RehearsalSettings
from optcal.planners.rehearsal.session_drive import bolt_up
from optcal.planners.rehearsal.session_recording import START_STAMP_NS, TOPICS, SessionRecorder
from optcal.planners.rehearsal.session_rehearsal import rehearse_session
from optcal.planners.session.runnable_session import SessionError
from optcal.planners.session.transition_check import body_clearance
from optcal.statics.joint_torque import joint_torques

ROOT = Path(__file__).resolve().parents[1]
SHORT = ROOT / "tests" / "data" / "rehearsal_session"
THROUGH = ROOT / "examples" / "through_iiwa"
HELD = RehearsalSettings(elbow_stiffness_Nm_rad=50.0)


@pytest.fixture(scope="module")
def setup():
    return load_setup(SHORT / "setup.toml")


@pytest.fixture(scope="module")
def physics(setup):
    return build_physics_model(setup, setup.chain, setup.base.T_nominal, setup.tool.T_nominal, RehearsalSettings())


@pytest.fixture(scope="module")
def held(setup):
    """The short session with the elbow held: the result, every drive block, and the recorder."""
    session = read_planned_session(SHORT, setup)
    blocks = []
    recorder = SessionRecorder(setup, session, HELD, np.zeros(6), seed=3)
    result = rehearse_session(setup, session, settings=HELD, consumers=[recorder, blocks.append])
    files, summary = recorder.close()
    return result, blocks, files, summary, session, recorder


def _site(pm, name):
    import mujoco

    data = mujoco.MjData(pm.model)
    return data, pm.model.site(name).id


def test_model_places_both_robots_as_optcal_kinematics_does(setup, physics):
    import mujoco

    rng = np.random.default_rng(0)
    data = mujoco.MjData(physics.model)
    T_tcp = plan_settings(setup).T_flange_tcp
    for _ in range(5):
        q = rng.uniform(setup.chain.lower_rad, setup.chain.upper_rad)
        a = rng.uniform(setup.measurer.lower_rad, setup.measurer.upper_rad)
        data.qpos[physics.limb_qpos], data.qpos[physics.measurer_qpos] = q, a
        mujoco.mj_kinematics(physics.model, data)
        for site, T in (
            ("limb/tool", setup.base.T_nominal @ fk(setup.chain, q[None])[0] @ setup.tool.T_nominal),
            ("measurer/tool", fk(setup.measurer, a[None])[0] @ T_tcp),
        ):
            k = physics.model.site(site).id
            np.testing.assert_allclose(data.site_xpos[k], T[:3, 3], atol=1e-12)
            np.testing.assert_allclose(data.site_xmat[k].reshape(3, 3), T[:3, :3], atol=1e-12)


def test_distance_sensors_are_the_planners_clearance(setup, physics, held):
    """MuJoCo's own collision distances of the capsule geoms = the planner's capsule clearance."""
    import mujoco

    session = held[4]
    rng = np.random.default_rng(1)
    rows = rng.choice(session.t_s.size, 40)
    q = session.q_limb_rad[rows] + np.deg2rad(5) * rng.standard_normal((40, 6))
    a = session.q_measurer_rad[rows] + np.deg2rad(20) * rng.standard_normal((40, 7))
    planner, _ = body_clearance(setup, q, a)
    data = mujoco.MjData(physics.model)
    engine = []
    for qi, ai in zip(q, a, strict=True):
        data.qpos[physics.limb_qpos], data.qpos[physics.measurer_qpos] = qi, ai
        mujoco.mj_forward(physics.model, data)
        engine.append(data.sensordata[physics.sensors["distance"]].min())
    assert (planner < 0).any() and (planner > 0.02).any()  # contacts and clear poses both tested
    np.testing.assert_allclose(engine, planner, atol=1e-9)


def test_setup_obstacles_are_geoms_measured_as_the_planner_measures_them(setup):
    import mujoco

    from optcal.app.setup_loading import parse_setup

    raw = tomllib.loads((SHORT / "setup.toml").read_text())
    raw["plan"] = {"obstacles": [{"name": "trunk", "a_m": [0.95, 0.0, 0.62], "b_m": [0.95, 0.0, 0.95], "radius_m": 0.12}]}
    with_trunk = parse_setup(raw, "<test>")
    pm = build_physics_model(with_trunk, with_trunk.chain, with_trunk.base.T_nominal, with_trunk.tool.T_nominal, RehearsalSettings())
    rows = [k for k, pair in enumerate(pm.distance_pairs) if pair[1] == "obstacle/trunk"]
    assert {pm.distance_pairs[k][0] for k in rows} >= {"limb/thigh", "measurer/iiwa_link_3"}
    session = read_planned_session(SHORT, setup)
    data = mujoco.MjData(pm.model)
    data.qpos[pm.limb_qpos], data.qpos[pm.measurer_qpos] = session.q_limb_rad[0], session.q_measurer_rad[0]
    mujoco.mj_forward(pm.model, data)
    planner, _ = body_clearance(with_trunk, session.q_limb_rad[:1], session.q_measurer_rad[:1])
    np.testing.assert_allclose(data.sensordata[pm.sensors["distance"]].min(), planner[0], atol=1e-9)


def test_masses_are_the_capsules_at_the_density_unless_the_urdf_gives_them(setup, physics, tmp_path):
    from optcal.planners.clearance.capsule_model import capsules_for

    caps = capsules_for("iiwa14")
    k = caps.indices_of("iiwa_link_2")[0]
    r, length = caps.radius_m[k], np.linalg.norm(caps.b_m[k] - caps.a_m[k])
    body = physics.model.body("measurer/iiwa_link_2").id
    np.testing.assert_allclose(physics.model.body_mass[body], 1000 * (np.pi * r**2 * length + 4 / 3 * np.pi * r**3), rtol=1e-9)
    assert any("iiwa14.urdf has no <inertial>" in n for n in physics.notes)
    text = setup.chain.urdf_path.read_text().replace(
        '<link name="thigh"/>',
        '<link name="thigh"><inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="3.25"/>'
        '<inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.004"/></inertial></link>',
    )
    urdf = tmp_path / "leg.urdf"
    urdf.write_text(text)
    limb = dataclasses.replace(setup.chain, urdf_path=urdf)
    pm = build_physics_model(setup, limb, setup.base.T_nominal, setup.tool.T_nominal, RehearsalSettings())
    thigh = pm.model.body("limb/thigh").id
    assert pm.model.body_mass[thigh] == pytest.approx(3.25)
    np.testing.assert_allclose(pm.model.body_ipos[thigh], [0, 0, 0.1], atol=1e-12)
    assert not any("thigh" in n for n in pm.notes)


def test_the_branch_of_a_configuration_is_the_one_that_made_it(setup):
    """Known answer: closed-form solutions of each of the 8 branches are found on their branch."""
    from optcal.planners.reachability.spherical_arm_ik import SphericalArm
    from optcal.planners.rehearsal.rehearsal_metrics import configuration_branch
    from optcal.planners.session.transition_check import branch_solution

    arm = SphericalArm.from_chain(setup.measurer)
    rng = np.random.default_rng(4)
    T = fk(setup.measurer, rng.uniform(-1.5, 1.5, (40, 7)))
    psi = rng.uniform(-np.pi, np.pi, 40)
    for b in range(8):
        q = branch_solution(arm, T, b, psi)
        ok = np.all(np.isfinite(q), axis=1) & (np.abs(q[:, [1, 3, 5]]).min(axis=1) > 0.05)  # off the singularities
        assert ok.sum() > 20
        np.testing.assert_array_equal(configuration_branch(arm, q[ok]), b)


def test_bolt_up_puts_the_flange_on_a_true_foot(setup, physics):
    """With the paper's offsets the foot is centimetres from the plan's: the flange is moved onto it."""
    session = read_planned_session(SHORT, setup)
    dq = np.deg2rad([PAPER_OFFSETS_DEG[j] for j in setup.chain.joint_names])
    data = bolt_up(physics, session.trajectory.positions[0] + dq, session.q_measurer_rad[0])
    a, b = physics.model.site("limb/tool").id, physics.model.site("measurer/tool").id
    np.testing.assert_allclose(data.site_xpos[a], data.site_xpos[b], atol=1e-9)
    np.testing.assert_allclose(data.site_xmat[a], data.site_xmat[b], atol=1e-9)


def test_the_short_session_with_a_held_elbow_is_clear(held):
    result = held[0]
    assert result.clear and result.exit_code == 0, result.flags()
    assert [m.label for m in result.moves] == ["home -> pose 1", "pose 1 -> pose 2", "pose 2 -> home"]
    assert max(m.max_deviation_rad for m in result.moves) < np.deg2rad(3)
    assert result.weld_error_m < 5e-4 and result.branch.kept
    assert result.min_clearance_m > 0.02 and not result.contacts
    doc = result.to_json()
    assert doc["schema"] == "optcal.rehearsal/1" and doc["verdict"] == "clear"
    assert "wall_s" not in doc["engine"] and doc["engine"]["steps"] == int(np.ceil(result.duration_s / 1e-3))  # reproducible
    assert set(doc["torques"]["measurer"]) == {f"a{k}" for k in range(1, 8)}
    assert doc["tracking"]["foot_max_error_mm"] < 5.0
    assert result.timeline.t_s.size == pytest.approx(result.duration_s * 100, abs=2)


def test_a_session_through_the_measurer_is_refused_then_rehearsed_into_the_contact():
    """plan --check refuses the move pose 1 -> pose 2; rehearse refuses it too, and --unchecked sees the contact there."""
    with pytest.raises(SessionError, match="move pose '1' -> pose '2'"):
        check_session(ROOT / "examples" / "setup.toml", THROUGH / "poses.csv")
    with pytest.raises(SessionError, match="unchecked=True"):  # a Python caller's words (the CLI says --unchecked)
        rehearse(ROOT / "examples" / "setup.toml", THROUGH, record=False)
    job = rehearse(ROOT / "examples" / "setup.toml", THROUGH, unchecked=True, record=False)
    result = job.result
    assert job.exit_code == 1 and not job.checked
    first = result.contacts[0]
    move = next(m for m in result.moves if m.label == "pose 1 -> pose 2")
    assert first.move == "pose 1 -> pose 2" and move.start_s <= first.start_s <= move.end_s
    assert first.bodies == ("limb/ankle", "measurer/iiwa_link_4") and first.max_depth_m > 0
    assert result.headline().startswith("flagged: contact limb/ankle with measurer/iiwa_link_4")


def test_a_planned_load_is_applied_by_the_measurer_and_carried_by_the_limb(setup, tmp_path):
    """During a loaded dwell the limb's servo carries J^T w more than before it (statics)."""
    plan = tmp_path / "plan"
    shutil.copytree(SHORT, plan)
    yaml_text = (plan / "leg_trajectory.yaml").read_text()  # positions only: linear, the dwells still
    (plan / "leg_trajectory.yaml").write_text("\n".join(ln for ln in yaml_text.splitlines() if "velocities" not in ln) + "\n")
    session = read_planned_session(SHORT, setup)
    q1 = session.q_limb_rad[session.measure == 1][0]
    w = np.array([0.0, 0.0, 60.0, 0.0, 2.0, 0.0])
    cells = ",".join(repr(float(np.rad2deg(v))) for v in q1)
    (plan / "plan.csv").write_text(
        "pose,q1,q2,q3,q4,q5,q6,fx,fy,fz,mx,my,mz\n"
        f"1,{cells},,,,,,\n1.1,{cells},{','.join(repr(float(v)) for v in w)}\n"
    )
    session = read_planned_session(plan, setup)
    dwell = [s for s in session.segments if s.kind == "dwell" and s.from_pose == 1]
    assert [s.label for s in dwell] == ["pose 1", "pose 1 load 1"] and dwell[1].wrench is not None
    blocks = []
    rehearse_session(setup, session, consumers=[blocks.append])
    t = np.concatenate([b.t_s for b in blocks])
    tau = np.concatenate([b.tau_limb_Nm for b in blocks])
    q = np.concatenate([b.q_limb_rad for b in blocks])

    def settled(seg: Segment):
        return (t > seg.end_s - 0.2 * (seg.end_s - seg.start_s)) & (t < seg.end_s)

    loaded, free = settled(dwell[1]), settled(dwell[0])
    expected = joint_torques(
        setup.chain, q[loaded].mean(0)[None], setup.base.T_nominal, setup.tool.T_nominal, w[None], frame="world"
    )[0]
    np.testing.assert_allclose(tau[loaded].mean(0) - tau[free].mean(0), -expected, atol=0.1)  # N·m, of about 10


def test_the_recording_reads_back_with_rosbags(held, tmp_path):
    from rosbags.highlevel import AnyReader

    _, blocks, files, summary, session, recorder = held
    for name, data in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(data)
    got: dict = {}
    with AnyReader([tmp_path / "recording"]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {v[0]: v[1] for k, v in TOPICS.items() if k != "wrench"}
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            header = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            assert header == stamp
            got.setdefault(conn.topic, []).append((stamp, msg))
    t = np.concatenate([b.t_s for b in blocks])
    sim_q = np.concatenate([b.q_limb_rad for b in blocks])
    sim_a = np.concatenate([b.q_measurer_rad for b in blocks])
    for topic, rate in (("/leg/joint_states", 500), ("/lbr/joint_states", 1000), ("/lbr/flange_pose", 100)):
        stamps = np.array([s for s, _ in got[topic]])
        assert stamps.size == pytest.approx(session.duration_s * rate, abs=1)
        np.testing.assert_array_equal(np.diff(stamps), 10**9 // rate)
    leg = got["/leg/joint_states"]
    assert list(leg[0][1].name) == list(session.trajectory.joint_names)
    at = np.searchsorted(t, (np.array([s for s, _ in leg]) - START_STAMP_NS) / 1e9 - 1e-7)
    err = np.array([m.position for _, m in leg]) - sim_q[at]
    assert np.abs(err).max() < 6 * HELD.limb_jitter_rad
    lbr = got["/lbr/joint_states"]
    assert list(lbr[0][1].name) == [f"lbr_A{k}" for k in range(1, 8)]
    a = np.array([m.position for _, m in lbr])
    error = np.stack([np.interp(t, recorder.knots, col) for col in recorder.errors.T], axis=1)  # per dwell
    assert np.abs(a - sim_a - error).max() < 6 * HELD.measurer_jitter_rad
    poses = got["/lbr/flange_pose"]
    T = fk(load_setup(SHORT / "setup.toml").measurer, a[9::10])  # the pose topic: FK of the recorded joints
    p = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in poses])
    quat = np.array([[m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z] for _, m in poses])
    np.testing.assert_allclose(p, T[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(quaternion_to_matrix(quat), T[:, :3, :3], atol=1e-12)
    assert summary["topics"]["/lbr/joint_states"]["messages"] == a.shape[0]


def test_each_measurement_carries_one_draw_of_the_setup_noise(setup, held):
    """The recorded joints move the tool frame by e ~ N(0, sigma^2) per dwell: 4000 dwells, in sigma units."""
    session = held[4]
    rng = np.random.default_rng(7)
    n = 4000
    starts = np.sort(rng.uniform(0, session.duration_s - 0.01, n))
    many = dataclasses.replace(
        session,
        segments=tuple(Segment("dwell", f"pose {k}", s, s + 1e-3, k, k) for k, s in enumerate(starts, start=1)),
    )
    recorder = SessionRecorder(setup, many, RehearsalSettings(), np.zeros(6), seed=11)
    recorder.close()
    a = many.planned_measurer_rad(starts)
    da = recorder.errors[1:-1:2]  # one row per dwell (each dwell's two knots carry the same error)
    T_tcp = plan_settings(setup).T_flange_tcp
    T0, T1 = fk(setup.measurer, a) @ T_tcp, fk(setup.measurer, a + da) @ T_tcp
    y_pos = (T1[:, :3, 3] - T0[:, :3, 3]) / setup.noise.sigma_position_m
    y_rot = log_so3(np.swapaxes(T0[:, :3, :3], 1, 2) @ T1[:, :3, :3]) / setup.noise.sigma_orientation_rad
    y = np.concatenate([y_pos, y_rot], axis=1)
    np.testing.assert_allclose(y.mean(axis=0), 0.0, atol=4 / np.sqrt(n))
    np.testing.assert_allclose(y.std(axis=0), 1.0, atol=0.06)
    assert abs(np.corrcoef(y.T)[np.triu_indices(6, 1)]).max() < 0.08


def test_cdr_template_writes_what_rosbags_serialises():
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types

    def build(v):
        stamp = T["builtin_interfaces/msg/Time"](sec=int(v["sec"]), nanosec=int(v["nanosec"]))
        return T["sensor_msgs/msg/JointState"](
            header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="base"),
            name=["j1", "j2", "j3"],
            position=np.asarray(v["position"], float),
            velocity=np.asarray(v["velocity"], float),
            effort=np.asarray(v["effort"], float),
        )

    fields = {"sec": ("i4", 1), "nanosec": ("u4", 1), "position": ("f8", 3), "velocity": ("f8", 3), "effort": ("f8", 3)}
    template = CdrTemplate(ts, "sensor_msgs/msg/JointState", build, fields)
    rng = np.random.default_rng(2)
    values = {
        "sec": rng.integers(0, 2**31 - 1, 50),
        "nanosec": rng.integers(0, 10**9, 50),
        **{k: rng.standard_normal((50, 3)) for k in ("position", "velocity", "effort")},
    }
    for k, raw in enumerate(template.pack(values)):
        assert raw == bytes(ts.serialize_cdr(build({f: values[f][k] for f in values}), "sensor_msgs/msg/JointState"))


def test_cli_rehearse_exit_codes(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["rehearse", "--setup", str(SHORT / "setup.toml"), "--plan", str(SHORT), "--out", str(out)]
    assert main([*args, "--elbow-stiffness", "50", "--no-recording", "--progress"]) == 0
    said = capsys.readouterr()
    assert "clear: no contact" in said.out and "rehearse: rehearsing the session: done" in said.err
    assert {"rehearsal.json", "rehearsal_model.xml"} <= {p.name for p in out.iterdir()}
    bad = ["rehearse", "--setup", str(SHORT / "setup.toml"), "--plan", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o2")]
    assert main(bad) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a folder" in err and not (tmp_path / "o2").exists()
    assert main([*args, "--elbow-stiffness", "-1"]) == 2
    assert "--elbow-stiffness" in capsys.readouterr().err


def test_rehearse_plan_folder_writes_the_job_and_returns_the_bag(tmp_path):
    """The lab loop's first half: plan folder in, the bag's folder out (for ``optcal extract``)."""
    bag = rehearse_plan_folder(SHORT / "setup.toml", SHORT, tmp_path / "r", elbow_stiffness_Nm_rad=50.0, seed=2)
    assert bag == tmp_path / "r" / "recording" and (bag / "recording.mcap").is_file() and (bag / "metadata.yaml").is_file()
    table = tomllib.loads((tmp_path / "r" / "recording.toml").read_text())["recording"]  # optcal extract's keys
    assert table["measurer_joint_states"] == "/lbr/joint_states" and table["limb_joint_names"]["q4"] == "q4"
    assert table["measurer_joint_names"]["a7"] == "lbr_A7" and table["stamps"] == "header" and "wrench" not in table
    doc = json.loads((tmp_path / "r" / "rehearsal.json").read_text())
    assert doc["recording"]["seed"] == 2 and doc["recording"]["topics"]["/leg/joint_states"]["rate_hz"] == pytest.approx(500)


def test_rehearse_help_has_a_description_an_example_and_the_exit_codes(capsys):
    assert main(["rehearse", "--help"]) == 0
    out = capsys.readouterr().out
    assert "example:" in out and "optcal rehearse" in out.split("example:")[1]
    assert "exit codes:" in out and "Exit 1 when a contact" in " ".join(out.split())


def test_a_plan_folder_that_does_not_hold_together_is_refused(setup, tmp_path):
    plan = tmp_path / "plan"
    shutil.copytree(SHORT, plan)
    (plan / "leg_trajectory.yaml").unlink()
    with pytest.raises(DataError, match=r"has no leg_trajectory\.yaml"):
        read_planned_session(plan, setup)
    shutil.copy(THROUGH / "leg_trajectory.yaml", plan / "leg_trajectory.yaml")
    with pytest.raises(DataError, match="not of one plan"):
        read_planned_session(plan, setup)
    text = (SHORT / "leg_trajectory.yaml").read_text().replace("  - q6", "  - ankle_roll")
    (plan / "leg_trajectory.yaml").write_text(text)
    with pytest.raises(DataError, match="not the setup's limb joints"):
        read_planned_session(plan, setup)


@pytest.mark.parametrize(
    ("change", "rule"),
    [
        ({"timestep_s": 0.0}, "timestep_s must be > 0"),
        ({"control_period_s": 0.0105}, "whole number"),
        ({"weld_time_constant_s": 0.001}, "twice timestep_s"),
        ({"elbow_stiffness_Nm_rad": float("nan")}, "finite"),
    ],
)
def test_settings_are_checked(change, rule):
    with pytest.raises(ArgumentError, match=rule):
        RehearsalSettings(**change)
