"""Several measuring sessions in one calibration: one base per session, the robot shared."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import frame_params, leg_raw, leg_setup, random_poses, truth_away

from optcal.app.cli import main
from optcal.app.setup_loading import parse_setup
from optcal.errors import ArgumentError, IdentifiabilityError, SetupError
from optcal.files.measurement_file import measurements_text, read_poses
from optcal.identification.enough_poses import generic_rank
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.identification.session_rank import minimum_session_poses
from optcal.identification.sessions import concatenate_sessions, pose_sessions
from optcal.kinematics.rigid_motion import frame_error
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import Truth, parse_truth, simulate_measurements


def _two_session_truth(setup, seed: int = 3) -> Truth:
    """Offsets of Table II, a shared tool, and two bases 20 mm / 5 deg and 40 mm / 8 deg away."""
    a = truth_away(setup, 20.0, 5.0, seed=seed)
    b = truth_away(setup, 40.0, 8.0, seed=seed + 1)
    return dataclasses.replace(
        a, session_frames={"day1": (a.T_world_base, a.T_foot_tool), "day2": (b.T_world_base, a.T_foot_tool)}
    )


def _session_poses(setup, n_per_session: int = 20, seed: int = 1):
    poses = random_poses(setup, 2 * n_per_session, seed=seed)
    return dataclasses.replace(poses, extra={"session": ["day1"] * n_per_session + ["day2"] * n_per_session})


def _quiet(setup):
    """The setup with noise-free measurements (the calibration still weights by its own noise)."""
    return dataclasses.replace(setup, noise=dataclasses.replace(setup.noise, sigma_position_m=0.0, sigma_orientation_rad=0.0))


def _truth_x(setup, problem, truth: Truth) -> np.ndarray:
    """The truth as a parameter vector of ``problem``, on the datum (q1 into every base, q6 into the tool)."""
    c = setup.chain
    Rz = frame_error([0, 0, 0], c.axes[0] * truth.offsets_rad[0])
    Rx = frame_error([0, 0, 0], c.axes[-1] * truth.offsets_rad[-1])
    reg = problem.parameters
    x = np.zeros(len(reg))
    offsets = truth.offsets_rad.copy()
    offsets[[0, -1]] = 0.0
    x[reg.group_indices("offset")] = offsets
    for name, (T_wb, T_ft) in truth.session_frames.items():
        x[[reg.index(f"base.{name}.{k}") for k in ("x", "y", "z", "rx", "ry", "rz")]] = frame_params(
            setup.base.T_nominal, T_wb @ Rz
        )
        tool = [f"tool.{name}.{k}" for k in ("x", "y", "z", "rx", "ry", "rz")]
        if tool[0] not in reg.names:
            tool = [f"tool.{k}" for k in ("x", "y", "z", "rx", "ry", "rz")]
        x[[reg.index(t) for t in tool]] = frame_params(setup.tool.T_nominal, Rx @ T_ft)
    return x


@pytest.mark.parametrize("tool_per_session", [False, True])
@pytest.mark.parametrize("orientation", [True, False])
def test_session_columns_match_finite_differences(tool_per_session, orientation):
    setup = dataclasses.replace(leg_setup(), tool_per_session=tool_per_session)
    poses = _session_poses(setup, 8)
    problem = build_problem(setup, poses)
    rng = np.random.default_rng(4)
    x_true = rng.normal(scale=0.02, size=problem.n_parameters)
    problem = problem.replace(T_world_tool_measured=problem.predict(x_true), use_orientation=orientation)
    x = x_true + rng.normal(scale=0.01, size=x_true.size)  # away from the solution: e_ori != 0
    J = problem.data_jacobian(x)
    h = 1e-6
    J_fd = np.column_stack(
        [
            (problem.data_residual(x + h * e) - problem.data_residual(x - h * e)) / (2 * h)
            for e in np.eye(problem.n_parameters)
        ]
    )
    np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-9 * np.abs(J).max())
    # a session's frame columns act on its own poses only
    reg = problem.parameters
    day2_rows = np.repeat(problem.session_index == 1, problem.rows_per_pose)
    base1 = [reg.index(f"base.day1.{c}") for c in ("x", "y", "z", "rx", "ry", "rz")]
    np.testing.assert_array_equal(J[np.ix_(day2_rows, base1)], 0.0)


def test_one_session_value_keeps_the_single_session_names():
    setup = leg_setup()
    poses = dataclasses.replace(random_poses(setup, 10), extra={"session": ["a"] * 10})
    problem = build_problem(setup, poses)
    assert problem.parameters.names == setup.parameters.names
    assert pose_sessions(poses) == ((), None)


def test_identifiability_per_session_names_the_datum_directions():
    """q1 is absorbed by every base's rotation about the q1 axis at once: one direction, one
    convention; the rank is one session's plus 6 per further base."""
    setup = leg_setup()
    single = build_problem(setup, random_poses(setup, 20, seed=2))
    problem = build_problem(setup, _session_poses(setup, 20, seed=2))
    ident = analyse_identifiability(problem)
    assert ident.rank == analyse_identifiability(single).rank + 6 == generic_rank(problem)
    assert ident.datum_of["offset.q1"] == ["base.day1.rz", "base.day2.rz"]
    assert {p for p in ident.datum_of["offset.q6"]} <= {f"tool.{c}" for c in ("x", "y", "z", "rx", "ry", "rz")}
    held = [n for n, how in zip(ident.names, ident.determined_by, strict=True) if how == "convention"]
    assert held == ["offset.q1", "offset.q6"]
    assert any("in every session at once (base.day1.rz, base.day2.rz)" in u for u in ident.unidentifiable)
    # numerically: moving q1 and rotating every base back about z leaves every prediction unchanged
    x = problem.zero()
    x[problem.parameters.index("offset.q1")] = 1e-3
    for s in ("day1", "day2"):
        x[problem.parameters.index(f"base.{s}.rz")] = -1e-3  # the leg's q1 axis is the base's own z
    np.testing.assert_allclose(problem.predict(x), problem.predict(problem.zero()), atol=1e-12)


def test_minimum_poses_per_session():
    setup = leg_setup()
    problem = build_problem(setup, _session_poses(setup, 10))
    assert minimum_session_poses(problem) == 1  # full pose: one pose fixes a base given the rest
    assert minimum_session_poses(problem.replace(use_orientation=False)) == 3  # points: 3, not collinear
    per_tool = build_problem(dataclasses.replace(setup, tool_per_session=True), _session_poses(setup, 10))
    assert minimum_session_poses(per_tool) == 3  # base and tool: two relative motions (AX = XB)


def test_noise_free_two_sessions_recover_both_bases_and_the_offsets():
    setup = leg_setup()
    truth = _two_session_truth(setup)
    meas = simulate_measurements(_quiet(setup), _session_poses(setup, 20), truth)
    result = solve_calibration(setup, meas)
    assert result.converged
    x_true = _truth_x(setup, result.problem, truth)
    np.testing.assert_allclose(result.x, x_true, rtol=0, atol=1e-8)
    T_wb, _ = result.problem.session_frames(result.x)
    Rz = frame_error([0, 0, 0], setup.chain.axes[0] * truth.offsets_rad[0])
    for s, name in enumerate(("day1", "day2")):
        np.testing.assert_allclose(T_wb[s], truth.session_frames[name][0] @ Rz, atol=1e-8)


def test_tool_per_session_noise_free_recovery():
    setup = dataclasses.replace(leg_setup(), tool_per_session=True)
    truth = _two_session_truth(setup)
    other_tool = truth_away(setup, 10.0, 3.0, seed=9).T_foot_tool
    truth = dataclasses.replace(
        truth, session_frames={**truth.session_frames, "day2": (truth.session_frames["day2"][0], other_tool)}
    )
    meas = simulate_measurements(_quiet(setup), _session_poses(setup, 20), truth)
    result = solve_calibration(setup, meas)
    assert "tool.day2.rz" in result.names
    np.testing.assert_allclose(result.x, _truth_x(setup, result.problem, truth), rtol=0, atol=1e-8)


def test_two_sessions_with_noise_within_four_sigma():
    setup = leg_setup()
    truth = _two_session_truth(setup)
    meas = simulate_measurements(setup, _session_poses(setup, 30), truth, seed=5)
    result = solve_calibration(setup, meas)
    assert result.converged
    x_true = _truth_x(setup, result.problem, truth)
    by = np.array(result.identifiability.determined_by)
    est = by == "data"
    z = (result.x[est] - x_true[est]) / result.std[est]
    assert np.abs(z).max() < 4.0, dict(zip(np.array(result.names)[est], z, strict=True))
    names = [n for n, e in zip(result.names, est, strict=True) if e]
    assert {"base.day1.rz", "base.day2.x", "offset.q4"} <= set(names)


def test_two_session_stds_are_honest_over_seeds():
    """rms(error / std) over 400 seeds within [0.9, 1.1] for every determined parameter.

    Fast path: one Gauss-Newton step from the truth on the simulated measurements (the noise is
    far below where the model's curvature matters), with the stds of the joint problem."""
    setup = leg_setup()
    truth = _two_session_truth(setup)
    poses = _session_poses(setup, 15, seed=7)
    problem = build_problem(setup, simulate_measurements(setup, poses, truth, seed=0))
    x_true = _truth_x(setup, problem, truth)
    ident = analyse_identifiability(problem, x_true)
    est = np.flatnonzero(ident.estimated)
    J = problem.replace(T_world_tool_measured=problem.predict(x_true)).data_jacobian(x_true)[:, est]
    cov = np.linalg.inv(J.T @ J)
    std = np.sqrt(np.diag(cov))
    pinv = cov @ J.T
    z = []
    for seed in range(400):
        meas = simulate_measurements(setup, poses, truth, seed=seed + 1)
        r = problem.replace(T_world_tool_measured=meas.T_world_tool).data_residual(x_true)
        z.append(-(pinv @ r) / std)
    ratio = np.sqrt(np.mean(np.square(z), axis=0))
    assert np.all((ratio > 0.9) & (ratio < 1.1)), dict(zip(np.array(problem.parameters.names)[est], ratio, strict=True))


def test_several_data_files_are_sessions(tmp_path):
    setup = leg_setup()
    truth = _two_session_truth(setup)
    meas = simulate_measurements(setup, _session_poses(setup, 12), truth, seed=2)
    one = measurements_text(meas)
    (tmp_path / "both.csv").write_text(one)
    for name in ("day1", "day2"):
        part = meas.subset(np.flatnonzero(np.array(meas.extra["session"]) == name))
        part = dataclasses.replace(part, extra={})
        (tmp_path / f"{name}.csv").write_text(measurements_text(part))
    files = [read_poses(tmp_path / f"{n}.csv", setup.chain.joint_names, True) for n in ("day1", "day2")]
    cat = concatenate_sessions(files)
    both = read_poses(tmp_path / "both.csv", setup.chain.joint_names, True)
    assert pose_sessions(cat)[0] == pose_sessions(both)[0] == ("day1", "day2")
    np.testing.assert_allclose(solve_calibration(setup, cat).x, solve_calibration(setup, both).x, atol=1e-12)


def test_session_with_too_few_poses_exits_2_naming_it(tmp_path, capsys):
    setup = leg_setup()
    truth = _two_session_truth(setup)
    poses = random_poses(setup, 21, seed=3)
    poses = dataclasses.replace(poses, extra={"session": ["day1"] * 20 + ["day2"]})
    meas = simulate_measurements(setup, poses, truth, seed=2)
    meas = dataclasses.replace(meas, has_orientation=False)
    path = tmp_path / "m.csv"
    path.write_text(measurements_text(meas))
    with pytest.raises(IdentifiabilityError, match=r"session 'day2' has 1 pose.*at least 3"):
        solve_calibration(setup, read_poses(path, setup.chain.joint_names, True))
    from helpers import EXAMPLE

    assert main(["calibrate", "--setup", str(EXAMPLE), "--data", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "session 'day2'" in err and "at least 3" in err


def test_tool_per_session_key_is_read_and_checked():
    raw = leg_raw(session={"tool_per_session": True, "target_std": {"offset_deg": 0.01}})
    from optcal.files.setup_file import setup_from_tables as parse_core_tables

    assert parse_core_tables(raw, "<t>").tool_per_session is True  # the core leaves the planner's keys to it
    assert parse_setup(leg_raw(), "<t>").tool_per_session is False
    with pytest.raises(SetupError, match=r"\[session\] tool_per_session must be true"):
        parse_setup(leg_raw(session={"tool_per_session": "yes"}), "<t>")


def test_simulate_truth_file_with_sessions_writes_a_two_session_file(tmp_path):
    from helpers import EXAMPLE

    setup = leg_setup()
    truth = parse_truth(
        {
            "offsets_deg": {"q4": 6.4},
            "sessions": {
                "day1": {"base": {"xyz_m": [0.95, 0.0, 0.55], "rpy_rad": [0.0, -1.5708, 0.0]}},
                "day2": {"base": {"xyz_m": [0.96, 0.01, 0.52], "rpy_rad": [0.02, -1.55, 0.01]}},
            },
        },
        setup,
    )
    assert list(truth.session_frames) == ["day1", "day2"]
    truth_file = tmp_path / "truth.toml"
    truth_file.write_text(
        '[offsets_deg]\nq4 = 6.4\n[sessions.day1.base]\nxyz_m = [0.95, 0.0, 0.55]\nrpy_rad = [0.0, -1.5708, 0.0]\n'
        '[sessions.day2.base]\nxyz_m = [0.96, 0.01, 0.52]\nrpy_rad = [0.02, -1.55, 0.01]\n'
    )
    plan = tmp_path / "plan.csv"
    from optcal.files.measurement_file import write_pose_list

    write_pose_list(plan, setup.chain.joint_names, random_poses(setup, 15, seed=4).q_rad)
    out = tmp_path / "m.csv"
    argv = ["simulate", "--setup", str(EXAMPLE), "--plan", str(plan), "--truth", str(truth_file), "--out", str(out)]
    assert main(argv) == 0
    meas = read_poses(out, setup.chain.joint_names, True)
    assert meas.n_poses == 30
    assert pose_sessions(meas)[0] == ("day1", "day2")
    assert main(["calibrate", "--setup", str(EXAMPLE), "--data", str(out), "--out", str(tmp_path / "cal")]) == 0
    import json

    doc = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert doc["base"] is None and set(doc["sessions"]) == {"day1", "day2"}
    assert doc["sessions"]["day2"]["n_poses"] == 15
    assert doc["sessions"]["day1"]["residuals"]["after"]["position_mm"]["rms"] < 1.0
    assert (tmp_path / "cal" / "calibrated.day2.urdf").exists()
    assert doc["robot"]["joints"] == list(setup.chain.joint_names)


def test_holdout_and_score_with_sessions(tmp_path, capsys):
    from helpers import EXAMPLE

    setup = leg_setup()
    meas = simulate_measurements(setup, _session_poses(setup, 20), _two_session_truth(setup), seed=6)
    path = tmp_path / "m.csv"
    path.write_text(measurements_text(meas))
    from optcal.app.calibrate_job import calibrate as calibrate_job

    job = calibrate_job(EXAMPLE, path, holdout=0.2, seed=1)
    offsets = next(row for row in job.holdout.levels if row.level == "offsets")
    assert offsets.converged and offsets.held_out.position_mm.max() < 1.5  # 0.15 mm noise, 20 mm / 5 deg bases
    assert main(["score", "--setup", str(EXAMPLE), "--data", str(path), "--out", str(tmp_path / "s")]) == 2
    assert "has 2 sessions (day1, day2); score rates one session" in capsys.readouterr().err


def test_two_step_refuses_several_sessions():
    setup = leg_setup()
    meas = simulate_measurements(setup, _session_poses(setup, 10), _two_session_truth(setup), seed=1)
    with pytest.raises(ArgumentError, match="method 'two-step' fits one base frame; with several sessions use 'lm'") as err:
        solve_calibration(setup, meas, method="two-step")
    assert err.value.argument == "method"  # the command line names its flag: --method 'two-step' fits …
