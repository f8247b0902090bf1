"""Prismatic joints: kinematics, identification Jacobian, recovery, honest stds, outputs."""

from pathlib import Path

import numpy as np
import pytest

from optcal.files.measurement_file import measurements_text, parse_poses
from optcal.files.measurement_format import parse_measurement_format
from optcal.files.setup_file import setup_from_tables
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.kinematics.chain import load_chain
from optcal.kinematics.forward_kinematics import fk_jacobian
from optcal.results.calibrated_model import calibrated_urdf, offsets_csv
from optcal.solvers import solve_lm
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import Truth, simulate_measurements
from tests.helpers import _fd_jacobian, assert_standard_normal, random_poses

URDF = Path(__file__).parent / "data" / "prismatic_arm.urdf"
TRUE_OFFSETS = np.array([0.012, 0.02, -0.03, 0.015, 0.04, -0.01])  # m for torso_lift, rad for the rest


def arm_setup(**tables):
    raw = {
        "robot": {"urdf": str(URDF), "base_link": "base_link", "tip_link": "tip"},
        "base": {"xyz_m": [1.1, 0.2, 0.1], "rpy_rad": [0.1, -0.2, 2.9]},
        "tool": {"xyz_m": [0.01, 0.02, -0.05], "rpy_rad": [0.0, 0.3, 0.0]},
        "noise": {"position_mm": 0.2, "orientation_deg": 0.02},
    }
    raw.update(tables)
    return setup_from_tables(raw, "<prismatic test>")


def arm_truth(setup, seed=4):
    from optcal.kinematics.rigid_motion import frame_error

    rng = np.random.default_rng(seed)
    return Truth(
        TRUE_OFFSETS.copy(),
        setup.base.T_nominal @ frame_error(rng.normal(0, 0.01, 3), rng.normal(0, 0.02, 3)),
        setup.tool.T_nominal @ frame_error(rng.normal(0, 0.005, 3), rng.normal(0, 0.02, 3)),
    )


def test_prismatic_chain_matches_pinocchio_and_its_jacobian_is_the_axis():
    chain = load_chain(URDF, "base_link", "tip")
    assert chain.joint_types[0] == "prismatic" and chain.prismatic.tolist() == [True] + [False] * 5
    t = np.random.default_rng(0).uniform(chain.lower_rad, chain.upper_rad, size=(20, chain.n_joints))
    T, J = fk_jacobian(chain, t)
    T_pin, J_pin = fk_jacobian(chain, t, "pinocchio")
    np.testing.assert_allclose(T, T_pin, atol=1e-12)
    np.testing.assert_allclose(J, J_pin, atol=1e-12)
    # finite differences of the FK in the joint: the tip moves along the axis, no rotation
    h = 1e-6
    tp, tm = t.copy(), t.copy()
    tp[:, 0] += h
    tm[:, 0] -= h
    Tp, Tm = fk_jacobian(chain, tp)[0], fk_jacobian(chain, tm)[0]
    v_local = np.einsum("nji,nj->ni", T[:, :3, :3], (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h))
    np.testing.assert_allclose(J[:, :3, 0], v_local, atol=1e-8)
    np.testing.assert_allclose(J[:, 3:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.abs(Tp[:, :3, :3] - Tm[:, :3, :3]).max(), 0.0, atol=1e-15)


@pytest.mark.parametrize("geometry", ["offsets", "lengths", "full"])
@pytest.mark.parametrize("orientation", [True, False])
def test_identification_jacobian_of_a_prismatic_chain_matches_finite_differences(geometry, orientation):
    setup = arm_setup(model={"geometry": geometry})
    meas = simulate_measurements(
        setup, random_poses(setup, 10, seed=2), arm_truth(setup), orientation=orientation
    )
    problem = build_problem(setup, meas)
    assert problem.parameters[problem.parameters.index("offset.torso_lift")].unit == "mm"
    x = np.random.default_rng(1).normal(0, 0.05, problem.n_parameters)
    J = problem.jacobian(x)
    J_fd = _fd_jacobian(problem, x)
    scale = np.abs(J).max(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    np.testing.assert_allclose(J / scale, J_fd / scale, atol=2e-7)


def test_prismatic_offset_is_named_in_the_identifiability_analysis():
    setup = arm_setup()
    ident = analyse_identifiability(build_problem(setup, random_poses(setup, 30)))
    held = [s for s in ident.unidentifiable if s.startswith("offset.torso_lift")]
    assert held == ["offset.torso_lift ≡ base translation along its own z (the torso_lift axis)"], (
        ident.unidentifiable
    )
    # with a base prior the slide is determined, in mm
    setup = arm_setup(
        base={"xyz_m": [1.1, 0.2, 0.1], "rpy_rad": [0.1, -0.2, 2.9], "prior_std_xyz_mm": [0.1] * 3}
    )
    ident = analyse_identifiability(build_problem(setup, random_poses(setup, 30)))
    assert ident.determined_by[setup.parameters.index("offset.torso_lift")] == "prior"


def _noise_free_estimate(setup, poses, truth):
    """The truth in the datum convention: the estimate on noise-free data (its fit is exact)."""
    quiet = arm_setup(noise={"position_mm": 1e-9, "orientation_deg": 1e-9})
    result = solve_calibration(quiet, simulate_measurements(quiet, poses, truth, seed=0))
    assert result.converged and result.after.position_mm.max() < 1e-7
    return result.x


def test_noise_free_recovery_of_a_prismatic_chain():
    setup = arm_setup(noise={"position_mm": 1e-9, "orientation_deg": 1e-9})
    truth = arm_truth(setup)
    poses = random_poses(setup, 30, seed=3)
    result = solve_calibration(setup, simulate_measurements(setup, poses, truth, seed=0))
    assert result.converged
    # noise 1e-9 mm: the fit is exact to that level
    np.testing.assert_allclose(result.after.position_mm, 0.0, atol=1e-7)
    np.testing.assert_allclose(result.after.orientation_deg, 0.0, atol=1e-7)
    # the datum: the slide is absorbed by the base (along z), arm_1 by the base rotation about
    # its axis, arm_5 by the tool; the others come back exactly
    held = {
        n
        for n, d in zip(result.names, result.identifiability.determined_by, strict=True)
        if d == "convention"
    }
    assert held == {"offset.torso_lift", "offset.arm_1_joint", "offset.arm_5_joint"}
    for k in (2, 3, 4):
        np.testing.assert_allclose(result.x[k], TRUE_OFFSETS[k], atol=1e-10)
    # the base translation known exactly: the slide's own offset comes back, in mm at the edges
    exact = Truth(truth.offsets_rad, truth.T_world_base.copy(), truth.T_foot_tool)
    xyz = setup.base.T_nominal[:3, 3]
    exact.T_world_base[:3, 3] = xyz
    base_known = arm_setup(
        noise={"position_mm": 1e-9, "orientation_deg": 1e-9},
        base={"xyz_m": xyz.tolist(), "rpy_rad": [0.1, -0.2, 2.9], "prior_std_xyz_mm": [0, 0, 0]},
    )
    result = solve_calibration(base_known, simulate_measurements(base_known, poses, exact, seed=0))
    assert result.converged
    doc = result.to_json()
    np.testing.assert_allclose(doc["offsets"]["torso_lift"]["value_mm"], 12.0, atol=1e-6)
    assert doc["offsets"]["torso_lift"]["determined_by"] == "prior"  # the fixed base resolves it
    assert "value_deg" in doc["offsets"]["arm_2_joint"]


def test_errors_over_std_of_a_prismatic_chain_are_standard_normal():
    setup = arm_setup()
    truth = arm_truth(setup)
    poses = random_poses(setup, 30, seed=8)
    ident = analyse_identifiability(build_problem(setup, poses))
    est = ident.estimated
    x_true = _noise_free_estimate(setup, poses, truth)
    z = []
    for seed in range(300):
        problem = build_problem(setup, simulate_measurements(setup, poses, truth, seed=seed))
        result = solve_lm(problem, ident, x0=x_true)  # from the truth: the same estimate, fewer evaluations
        assert result.converged
        z.append((result.x[est] - x_true[est]) / result.std[est])
    assert_standard_normal(np.array(z))


def test_calibrated_urdf_keeps_the_joint_prismatic_and_reproduces_the_model(tmp_path):
    setup = arm_setup(
        model={"geometry": "full"},
        base={"xyz_m": [1.1, 0.2, 0.1], "rpy_rad": [0.1, -0.2, 2.9], "prior_std_xyz_mm": [0.1] * 3},
    )
    poses = random_poses(setup, 40, seed=5)
    result = solve_calibration(setup, simulate_measurements(setup, poses, arm_truth(setup), seed=1))
    T_wb, T_ft = result.frames()
    offsets = result.x[result.problem.parameters.group_indices("offset")]
    text = calibrated_urdf(result.problem.chain_at(result.x), T_wb, T_ft, offsets)
    assert '<joint name="torso_lift" type="prismatic">' in text
    path = tmp_path / "calibrated.urdf"
    path.write_text(text)
    chain = load_chain(path, "world", "tool")
    assert chain.joint_types[0] == "prismatic"
    T_urdf = fk_jacobian(chain, poses.q_rad)[0]
    np.testing.assert_allclose(T_urdf, result.problem.predict(result.x), atol=1e-12)
    csv_lines = offsets_csv(result).splitlines()
    assert csv_lines[0] == "joint,offset_deg,std_deg,determined_by,offset_mm,std_mm"
    assert csv_lines[1].startswith("torso_lift,,,prior,")


def test_prismatic_readings_follow_the_length_unit():
    setup = arm_setup()
    meas = simulate_measurements(setup, random_poses(setup, 5), arm_truth(setup))
    for table in ({}, {"length_unit": "m", "angle_unit": "rad"}):
        fmt = parse_measurement_format(table)
        text = measurements_text(meas, fmt, setup.chain.prismatic)
        back = parse_poses(text, setup.chain.joint_names, True, fmt=fmt, prismatic=setup.chain.prismatic)
        np.testing.assert_allclose(back.q_rad, meas.q_rad, rtol=1e-15, atol=1e-15)
    row = measurements_text(meas, parse_measurement_format({}), setup.chain.prismatic).splitlines()[1]
    np.testing.assert_allclose(float(row.split(",")[1]), meas.q_rad[0, 0] * 1000, rtol=1e-15)


def test_cli_simulates_and_calibrates_a_prismatic_arm_in_the_figaroh_layout(tmp_path, capsys):
    import json

    from optcal.app.cli import main
    from optcal.files.measurement_file import write_pose_list

    base = f'robot = {{ urdf = "{URDF.as_posix()}", base_link = "base_link", tip_link = "tip" }}\n'
    frames = (
        "[base]\nxyz_m = [1.1, 0.2, 0.1]\nrpy_rad = [0.1, -0.2, 2.9]\nprior_std_xyz_mm = [0.1, 0.1, 0.1]\n"
        "[tool]\nxyz_m = [0.01, 0.02, -0.05]\nrpy_rad = [0.0, 0.3, 0.0]\n"
        "[noise]\nposition_mm = 0.2\norientation_deg = 0.02\n"
    )
    (tmp_path / "setup.toml").write_text(base + frames + '[measurements]\nformat = "figaroh"\n')
    (tmp_path / "plain.toml").write_text(base + frames)
    (tmp_path / "truth.toml").write_text(
        "[offsets_mm]\ntorso_lift = 12.0\n[offsets_deg]\narm_3_joint = 1.5\n"
    )
    setup = arm_setup()
    q = random_poses(setup, 30, seed=11).q_rad
    # a pose list is optcal's own: joints in deg, the prismatic one in mm
    write_pose_list(tmp_path / "plan.csv", setup.chain.joint_names, q, prismatic=setup.chain.prismatic)
    args = ["--setup", str(tmp_path / "setup.toml")]
    assert (
        main(
            [
                "simulate",
                *args,
                "--plan",
                str(tmp_path / "plan.csv"),
                "--truth",
                str(tmp_path / "truth.toml"),
                "--out",
                str(tmp_path / "m.csv"),
            ]
        )
        == 0
    )
    header = (tmp_path / "m.csv").read_text().splitlines()[0]
    assert (
        header
        == "pose,torso_lift,arm_1_joint,arm_2_joint,arm_3_joint,arm_4_joint,arm_5_joint,x1,y1,z1,phix1,phiy1,phiz1"
    )
    assert main(["calibrate", *args, "--data", str(tmp_path / "m.csv"), "--out", str(tmp_path / "cal")]) == 0
    out = capsys.readouterr().out
    assert "Joint offsets dq (t = q + dq), deg (prismatic: mm):" in out
    doc = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    lift = doc["offsets"]["torso_lift"]
    assert abs(lift["value_mm"] - 12.0) < 4 * lift["std_mm"]
    arm3 = doc["offsets"]["arm_3_joint"]
    assert abs(arm3["value_deg"] - 1.5) < 4 * arm3["std_deg"]
    assert 'type="prismatic"' in (tmp_path / "cal" / "calibrated.urdf").read_text()
    # the same file read with the defaults: refused, naming the setup key
    plain = [
        "calibrate",
        "--setup",
        str(tmp_path / "plain.toml"),
        "--data",
        str(tmp_path / "m.csv"),
        "--out",
        str(tmp_path / "x"),
    ]
    assert main(plain) == 2
    assert 'angle_unit = "rad"' in capsys.readouterr().err


def test_torch_backend_hands_a_prismatic_chain_to_numpy_and_refuses_it_by_name():
    pytest.importorskip("torch")
    from optcal.errors import ModelError
    from optcal.kinematics.forward_kinematics import fk
    from optcal.kinematics.torch_kinematics import TorchChain

    chain = load_chain(URDF, "base_link", "tip")
    t = np.random.default_rng(3).uniform(chain.lower_rad, chain.upper_rad, size=(7, chain.n_joints))
    T, J = fk_jacobian(chain, t)
    T_t, J_t = fk_jacobian(chain, t, "torch")
    np.testing.assert_allclose(T_t, T, atol=0)
    np.testing.assert_allclose(J_t, J, atol=0)
    np.testing.assert_allclose(fk(chain, t, "torch"), T, atol=0)
    with pytest.raises(ModelError, match="torso_lift is prismatic; use backend='numpy'"):
        TorchChain.from_chain(chain)


def test_link_frames_of_a_chain_starting_with_a_prismatic_joint():
    """Each link's frame is a rigid motion (a first prismatic joint on a base-aligned chain moves
    no rotation: the link keeps the identity, never NaN), and the last link's frame times the
    tip offset is the forward kinematics (found by mypy: the identity was left as None)."""
    from optcal.kinematics.forward_kinematics import fk, link_frames

    chain = load_chain(URDF, "base_link", "tip")
    rng = np.random.default_rng(1)
    t = rng.uniform(chain.lower_rad, chain.upper_rad, size=(5, chain.n_joints))
    T = link_frames(chain, t)
    assert np.isfinite(T).all()
    R = T[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(T[:, -1] @ chain.T_last_tip, fk(chain, t), atol=1e-12)
