"""Apply a calibration (issue 27): calibrated_full.urdf, controller_offsets.yaml, compensated commands."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

import optcal
from optcal.app.cli import main
from optcal.errors import DataError, ModelError
from optcal.files.measurement_file import PoseSet
from optcal.files.setup_file import setup_from_tables
from optcal.identification.problem_from_setup import build_problem
from optcal.kinematics.chain import load_chain
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import inverse_transform
from optcal.results.calibrated_full_urdf import BASE_JOINT, WORLD_LINK, calibrated_full_urdf
from optcal.results.calibrated_model import controller_offsets_yaml
from optcal.results.calibration_file import calibrated_model
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import Truth, simulate_measurements, true_poses
from tests.helpers import (
    EXAMPLE,
    assert_only_chain_origins_changed,
    leg_setup,
    random_poses,
    truth_away,
    xml_tree,
)

DATA = Path(__file__).parent / "data"
ROBOT = DATA / "two_arm_robot.urdf"
CHAIN = ("r_lift", "r_shoulder", "r_elbow", "r_wrist")


def _arm_setup(geometry: str = "full"):
    raw = {
        "robot": {"urdf": str(ROBOT), "base_link": "torso_link", "tip_link": "r_tool_link"},
        "base": {"xyz_m": [0.6, 0.1, 0.2], "rpy_rad": [0.1, -0.2, 0.3]},
        "tool": {"xyz_m": [0.0, 0.0, 0.03], "rpy_rad": [0.0, 0.0, 0.0]},
        "model": {"geometry": geometry},
    }
    return setup_from_tables(raw, "<arm setup>")


def _calibrated_arm(seed: int = 0):
    """The arm with random offsets, placement errors (about 1 mm, 0.5 deg), base and tool errors."""
    setup = _arm_setup()
    rng = np.random.default_rng(seed)
    q = rng.uniform(setup.chain.lower_rad, setup.chain.upper_rad, size=(12, 4))
    problem = build_problem(setup, PoseSet(setup.chain.joint_names, q))
    x = np.array([rng.normal(0, 1e-3 if p.kind == "length" else 0.01) for p in problem.parameters])
    return setup, problem, x, q


@pytest.mark.parametrize("base_joint", [False, True])
def test_calibrated_full_urdf_changes_only_the_chain_origins(base_joint):
    """Element by element: every element outside the chain's joint origins as written (comments,
    meshes, inertias, other limbs, transmissions, ros2_control and its same-named joints); the
    chain joints keep every other child; a joint written without an origin gets one."""
    setup, problem, x, _ = _calibrated_arm()
    T_wb, _ = problem.frames(x)
    offsets = x[problem.parameters.group_indices("offset")]
    text = calibrated_full_urdf(setup.chain, problem.chain_at(x), offsets, T_wb if base_joint else None)
    before, after = xml_tree(ROBOT.read_text()), xml_tree(text)
    extra = list(after)[len(before) :]
    if base_joint:  # appended: a comment, the world link, the fixed joint to the root
        assert [e.tag for e in extra][1:] == ["link", "joint"] and extra[1].get("name") == WORLD_LINK
        assert extra[2].get("name") == BASE_JOINT and extra[2].find("child").get("link") == "base_link"
    else:
        assert extra == []
    assert assert_only_chain_origins_changed(ROBOT.read_text(), text, CHAIN) == len(CHAIN)
    # the same-named joints inside <transmission> and <ros2_control> are untouched (compared above)
    assert after.find("ros2_control/joint").attrib == {"name": "r_elbow"}
    assert text.count("calibrated by optcal") == 1


def test_calibrated_full_urdf_in_pinocchio_is_the_calibrated_model(tmp_path):
    """Loaded by pinocchio, the whole file's chain gives the calibrated model's FK to 1e-9: from the
    chain's base (offsets and geometry folded) and, with the base joint, from the world link."""
    setup, problem, x, q = _calibrated_arm(seed=1)
    T_wb, T_ft = problem.frames(x)
    offsets = x[problem.parameters.group_indices("offset")]
    cal = problem.chain_at(x)
    for base_joint in (False, True):
        path = tmp_path / f"calibrated_full_{base_joint}.urdf"  # meshes are package:// URIs: no folder needed
        path.write_text(calibrated_full_urdf(setup.chain, cal, offsets, T_wb if base_joint else None))
        if base_joint:
            chain = load_chain(path, WORLD_LINK, "r_tool_link")
            expected = problem.predict(x) @ inverse_transform(T_ft)
        else:
            chain = load_chain(path, "torso_link", "r_tool_link")
            expected = fk(cal, q + offsets)
        got = np.stack([chain.fk_pinocchio(qi) for qi in q])
        np.testing.assert_allclose(got, expected, atol=1e-9)
        assert chain.joint_names == CHAIN and list(chain.prismatic) == [True, False, False, False]
        np.testing.assert_allclose(chain.lower_rad, setup.chain.lower_rad)  # limits as written
        import pinocchio as pin

        assert pin.buildModelFromUrdf(str(path)).njoints == pin.buildModelFromUrdf(str(ROBOT)).njoints
    # a base link below a moving joint cannot take the measured base as a fixed joint
    moving = dataclasses.replace(setup.chain, base_link="l_upper")
    with pytest.raises(ModelError, match="hangs below the moving joint"):
        calibrated_full_urdf(moving, cal, offsets, T_wb)


def test_calibrate_writes_the_full_urdf_and_controller_offsets(tmp_path):
    """optcal calibrate --base-joint: calibrated_full.urdf reproduces the result's T_world_tip in
    pinocchio; controller_offsets.yaml reads in a YAML parser with the result's offsets (t = q + dq)."""
    sim = tmp_path / "m.csv"
    assert main(["simulate", "--setup", str(EXAMPLE), "--plan", str(EXAMPLE.parent / "plan.csv"),
                 "--truth", str(EXAMPLE.parent / "truth.toml"), "--out", str(sim), "--seed", "1"]) == 0  # fmt: skip
    out = tmp_path / "cal"
    assert main(["calibrate", "--setup", str(EXAMPLE), "--data", str(sim), "--out", str(out), "--base-joint"]) == 0
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["encoders"]["side"] == "link"
    job = optcal.calibrate(EXAMPLE, optcal.read_poses(sim, tuple(doc["robot"]["joints"])))
    r = job.result
    chain = load_chain(out / "calibrated_full.urdf", WORLD_LINK, r.problem.chain.tip_link)
    _T_wb, T_ft = r.frames()
    got = np.stack([chain.fk_pinocchio(qi) for qi in r.problem.q_rad])
    np.testing.assert_allclose(got, r.problem.predict(r.x) @ inverse_transform(T_ft), atol=1e-9)
    offsets = yaml.safe_load((out / "controller_offsets.yaml").read_text())
    assert offsets["convention"] == "t = q + dq"
    for joint, entry in doc["offsets"].items():
        assert offsets["joint_offsets"][joint] == pytest.approx(np.deg2rad(entry["value_deg"]), abs=1e-15)
        assert offsets["joints"][joint]["determined_by"] == entry["determined_by"]
        assert (offsets["joints"][joint]["std"] is None) == (entry["std_deg"] is None)


def test_controller_offsets_of_a_prismatic_joint_are_in_metres():
    offsets_setup = _arm_setup("offsets")
    poses = random_poses(offsets_setup, 30, seed=5)
    true = Truth(np.array([0.002, 0.01, -0.02, 0.015]), offsets_setup.base.T_nominal, offsets_setup.tool.T_nominal)
    result = solve_calibration(offsets_setup, simulate_measurements(offsets_setup, poses, true, seed=3))
    doc = yaml.safe_load(controller_offsets_yaml(result))
    assert doc["joints"]["r_lift"]["type"] == "prismatic"
    assert doc["joints"]["r_lift"]["offset"] == pytest.approx(result.value("offset.r_lift"), abs=0)
    assert doc["joints"]["r_lift"]["offset_mm"] == pytest.approx(1000 * result.value("offset.r_lift"))
    assert doc["joints"]["r_shoulder"]["offset_deg"] == pytest.approx(np.rad2deg(result.value("offset.r_shoulder")))
    # an offset and a std like 1e-05 are written 1.0e-05: PyYAML (YAML 1.1, ROS 2's Python tools) reads them as floats
    i = result.problem.parameters.names.index("offset.r_lift")
    x, std = result.x.copy(), result.std.copy()
    x[i], std[i] = 1e-05, 2e-07
    tiny = yaml.safe_load(controller_offsets_yaml(dataclasses.replace(result, x=x, std=std)))
    assert tiny["joint_offsets"]["r_lift"] == 1e-05 and tiny["joints"]["r_lift"]["offset"] == 1e-05
    assert tiny["joints"]["r_lift"]["std"] == 2e-07 and isinstance(tiny["joints"]["r_lift"]["offset_mm"], float)


# ------------------------------------------------------------------ compensation


def _leg_case(seed: int = 1, n: int = 40, **tables):
    """A leg measured on a true robot (base and tool 4 mm / 0.5 deg away, Table II offsets), calibrated."""
    setup = leg_setup(**tables)
    truth = truth_away(setup, mm=4.0, deg=0.5)
    poses = random_poses(setup, n, seed=seed)
    return setup, truth, optcal.calibrate(setup, simulate_measurements(setup, poses, truth, seed=seed + 10))


def _mid_range(setup, n: int, seed: int) -> np.ndarray:
    c = setup.chain
    u = np.random.default_rng(seed).uniform(0.2, 0.8, size=(n, c.n_joints))
    return c.lower_rad + u * (c.upper_rad - c.lower_rad)


def test_compensated_joints_bring_the_true_robot_to_the_nominal_targets():
    """Through the simulated true robot, the compensated commands reach the nominal model's poses at
    the commanded joints within the calibration's predicted error; the commands as given miss by mm."""
    setup, truth, cal = _leg_case()
    q_c = _mid_range(setup, 25, seed=4)
    job = optcal.compensate(setup, cal, targets=PoseSet(setup.chain.joint_names, q_c))
    r = job.result
    assert r.position_error_mm.max() < 1e-6 and r.orientation_error_deg.max() < 1e-6
    T_true = true_poses(setup, r.q_rad, truth)
    z = (T_true[:, :3, 3] - r.T_target[:, :3, 3]) * 1000.0 / r.predicted_std_mm
    assert np.abs(z).max() < 4.0, np.abs(z).max()
    miss = np.linalg.norm(true_poses(setup, q_c, truth)[:, :3, 3] - r.T_target[:, :3, 3], axis=1) * 1000.0
    assert miss.min() > 50 * r.predicted_std_mm.max()
    assert job.targets_from == "nominal"
    # the nominal targets: the nominal robot in the calibrated frames at the commanded joints
    T_wb, T_ft = cal.result.frames()
    np.testing.assert_allclose(r.T_target, T_wb @ fk(setup.chain, q_c) @ T_ft, atol=1e-12)


def _loads(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(0, 30.0, (n, 3)), rng.normal(0, 4.0, (n, 3))], axis=1)


def test_compensation_with_compliance_takes_out_the_load_deflection():
    """With [model] compliance, the commands under a load reach the targets on the true compliant
    robot (loaded the same way); the rigid compensation of the same calibration does not."""
    setup = leg_setup(model={"compliance": True})
    truth = dataclasses.replace(
        truth_away(setup, mm=4.0, deg=0.5), compliance=np.array([1.0, 2.0, 1.5, 1.0, 3.0, 2.0]) * 1e-4
    )
    poses = dataclasses.replace(random_poses(setup, 50, seed=2), wrench=_loads(50, 3))
    cal = optcal.calibrate(setup, simulate_measurements(setup, poses, truth, seed=4))
    q_c, w = _mid_range(setup, 12, seed=5), _loads(12, 6)
    r = optcal.compensate(setup, cal, targets=PoseSet(setup.chain.joint_names, q_c, wrench=w)).result
    assert np.abs(r.deflection_rad).max() > np.deg2rad(0.05)  # the loads bend the joints
    T_true = true_poses(setup, r.q_rad, truth, wrench=w)
    z = (T_true[:, :3, 3] - r.T_target[:, :3, 3]) * 1000.0 / r.predicted_std_mm
    assert np.abs(z).max() < 4.0, np.abs(z).max()
    rigid = optcal.compensate(setup, cal, targets=PoseSet(setup.chain.joint_names, q_c)).result
    miss = np.linalg.norm(true_poses(setup, rigid.q_rad, truth, wrench=w)[:, :3, 3] - r.T_target[:, :3, 3], axis=1)
    assert np.median(miss) * 1000.0 > 10 * np.linalg.norm(r.predicted_std_mm, axis=1).max()


def _trajectory_yaml(setup, n: int = 7) -> str:
    q = _mid_range(setup, n, seed=8)
    t = np.arange(n) * 1.5
    v = np.zeros_like(q)
    v[1:-1] = (q[2:] - q[:-2]) / (t[2:] - t[:-2])[:, None]
    points = [
        {"positions": q[k].tolist(), "velocities": v[k].tolist(), "time_from_start": {"sec": int(t[k]), "nanosec": round((t[k] % 1) * 1e9)}}
        for k in range(n)
    ]
    return yaml.safe_dump({"joint_names": list(setup.chain.joint_names), "points": points})


def test_a_compensated_trajectory_as_the_controller_plays_it(tmp_path, monkeypatch):
    """The consumer's view: both trajectories sampled at 1 kHz as joint_trajectory_controller
    interpolates them (cubic Hermite); between the points too, the calibrated model on the
    compensated path follows the nominal model on the commanded one, within the joint limits."""
    from optcal.planners.session.controller_interpolation import (
        parse_joint_trajectory_yaml,
        sample_trajectory,
    )

    setup, _truth, cal = _leg_case()
    path = tmp_path / "leg_trajectory.yaml"
    path.write_text(_trajectory_yaml(setup))
    (tmp_path / "cal").mkdir()
    cal.write(tmp_path / "cal")
    from optcal.app.compensate_job import Compensation

    made, files = [], Compensation.files
    monkeypatch.setattr(Compensation, "files", lambda job: made.append(1) or files(job))
    assert main(["compensate", "--setup", str(EXAMPLE), "--calibration", str(tmp_path / "cal"),
                 "--trajectory", str(path), "--out", str(tmp_path / "comp")]) == 0  # fmt: skip
    assert len(made) == 1  # written and listed from one rendering (a long trajectory's YAML takes seconds)
    assert sorted(p.name for p in (tmp_path / "comp").iterdir() if not p.name.startswith(".")) == [
        "compensated.csv", "compensated_trajectory.yaml", "compensation.json"
    ]  # fmt: skip
    commanded = parse_joint_trajectory_yaml(path.read_text())
    played = parse_joint_trajectory_yaml((tmp_path / "comp" / "compensated_trajectory.yaml").read_text())
    np.testing.assert_array_equal(played.t_s, commanded.t_s)
    t = np.arange(0.0, commanded.duration_s, 1e-3)
    q_cmd, _, _ = sample_trajectory(commanded, t)
    q_cal, _, _ = sample_trajectory(played, t)
    assert np.all(q_cal >= setup.chain.lower_rad - 1e-12) and np.all(q_cal <= setup.chain.upper_rad + 1e-12)
    model = calibrated_model(setup, cal)
    nominal = model.problem(setup, PoseSet(setup.chain.joint_names, q_cmd))
    target = nominal.predict(nominal.zero())
    calibrated = model.problem(setup, PoseSet(setup.chain.joint_names, q_cal))
    got = calibrated.predict(model.x_on(calibrated))
    gap_mm = np.linalg.norm(got[:, :3, 3] - target[:, :3, 3], axis=1) * 1000.0
    raw = calibrated.replace(q_rad=q_cmd).predict(model.x_on(calibrated))
    raw_mm = np.linalg.norm(raw[:, :3, 3] - target[:, :3, 3], axis=1) * 1000.0
    assert gap_mm.max() < 0.01 and raw_mm.min() > 1.0, (gap_mm.max(), raw_mm.min())


def test_a_target_beyond_the_joint_limits_is_refused_by_name(tmp_path):
    setup, truth, cal = _leg_case()
    q_c = _mid_range(setup, 3, seed=9)
    k = setup.chain.joint_names.index("q5")
    q_c[1, k] = setup.chain.upper_rad[k]  # the calibration says q5 reads 8.4 deg low: beyond the limit
    with pytest.raises(DataError, match=r"target 2 is not reached within the joint limits .*q5 at their limits") as err:
        optcal.compensate(setup, cal, targets=PoseSet(setup.chain.joint_names, q_c, labels=("1", "2", "3")))
    # how far inside the limit it was commanded, what the calibration asks of the joint there, and the fix
    asked = re.search(r"q5 commanded (\S+) deg inside its upper limit, the calibration asks (\S+) deg", str(err.value))
    assert asked is not None and float(asked.group(1)) == 0.0, str(err.value)
    assert float(asked.group(2)) == pytest.approx(-np.rad2deg(truth.offsets_rad[k]), abs=0.05), str(err.value)
    assert "inside the joint limits" in str(err.value) and "--iso9283" in str(err.value)
    with pytest.raises(optcal.ArgumentError, match="give exactly one"):
        optcal.compensate(setup, cal)
    # the command: exit 2, one line naming the file and the target, nothing written
    from optcal.files.measurement_file import write_pose_list

    targets = write_pose_list(tmp_path / "targets.csv", setup.chain.joint_names, q_c)
    cal.write(tmp_path / "cal")
    out = tmp_path / "comp"
    args = ["compensate", "--setup", str(EXAMPLE), "--calibration", str(tmp_path / "cal"), "--targets", str(targets)]
    assert main([*args, "--out", str(out)]) == 2 and not out.exists()


def test_target_joints_recover_known_joints():
    """Targets at the model's own poses of known joints, searched from 5 deg away: found to 1e-9
    (a 6-joint leg: one solution nearby); position-only targets on the 4-joint arm: reached."""
    from optcal.identification.target_joints import target_joints

    setup = leg_setup()
    q_true = _mid_range(setup, 20, seed=11)
    problem = build_problem(setup, PoseSet(setup.chain.joint_names, q_true))
    x = np.random.default_rng(2).normal(0, 0.01, problem.n_parameters)  # any model: offsets, frames
    targets = problem.replace(T_world_tool_measured=problem.predict(x))
    start = q_true + np.deg2rad(5.0) * np.random.default_rng(3).choice([-1, 1], size=q_true.shape)
    q, steps = target_joints(targets, x, start)
    np.testing.assert_allclose(q, q_true, atol=1e-9)
    assert steps < 20
    arm = _arm_setup("offsets")
    q_arm = random_poses(arm, 8, seed=4).q_rad
    arm_problem = build_problem(arm, PoseSet(arm.chain.joint_names, q_arm))
    T = arm_problem.predict(arm_problem.zero())
    pos_only = arm_problem.replace(T_world_tool_measured=T, use_orientation=False)
    q2, _ = target_joints(pos_only, pos_only.zero(), np.clip(q_arm + 0.05, arm.chain.lower_rad, arm.chain.upper_rad), position_only=True)
    e_pos, _ = pos_only.replace(q_rad=q2).pose_errors(pos_only.zero())
    assert np.abs(e_pos).max() < 1e-9


def test_calibrated_full_urdf_refuses_what_it_cannot_edit(tmp_path):
    setup, problem, x, _ = _calibrated_arm()
    cal, offsets = problem.chain_at(x), x[problem.parameters.group_indices("offset")]
    latin = tmp_path / "latin.urdf"
    latin.write_bytes(ROBOT.read_bytes().replace(b'encoding="utf-8"', b'encoding="ISO-8859-1"'))
    with pytest.raises(ModelError, match="re-save the URDF as UTF-8"):
        calibrated_full_urdf(dataclasses.replace(setup.chain, urdf_path=latin), cal, offsets)
    other = tmp_path / "other.urdf"
    other.write_text(ROBOT.read_text().replace('name="r_wrist"', 'name="r_wrist_renamed"'))
    with pytest.raises(ModelError, match="r_wrist"):
        calibrated_full_urdf(dataclasses.replace(setup.chain, urdf_path=other), cal, offsets)
    with pytest.raises(ModelError, match="already has a link 'torso_link'"):
        calibrated_full_urdf(setup.chain, cal, offsets, np.eye(4), world_link="torso_link")
