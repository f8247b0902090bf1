"""Loads for an elastostatic calibration: candidates, both robots' torque limits, the (pose, load) design."""

import dataclasses

import numpy as np
import pytest

from optcal.errors import ArgumentError
from optcal.files.pose_set import PoseSet
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.design.load_design import (
    candidate_wrenches,
    feasible_loads,
    loaded_problem,
    plan_loads,
    predicted_std,
)
from optcal.planners.reachability.measurer import measurer_reachability
from optcal.statics.effort_limits import effort_limits
from optcal.statics.joint_torque import joint_torques
from tests.helpers import leg_setup, random_poses


def _reachable(setup, n, seed):
    q = random_poses(setup, n, seed=seed).q_rad
    T = setup.base.T_nominal @ fk(setup.chain, q) @ setup.tool.T_nominal
    arm = setup.measurer
    reach, _ = measurer_reachability(arm, T, arm.lower_rad, arm.upper_rad, np.deg2rad(5.0))
    return q[reach.ok], reach.q_rad[reach.ok]


def test_the_iiwa_torque_limits_are_model_data_and_the_leg_efforts_come_from_its_urdf():
    setup = leg_setup()
    np.testing.assert_array_equal(effort_limits(setup.measurer), [320, 320, 176, 176, 110, 40, 40])
    np.testing.assert_array_equal(effort_limits(setup.chain), np.full(6, 100.0))


def test_candidates_are_none_and_plus_minus_along_the_tool_axes():
    W = candidate_wrenches(30.0, 5.0)
    assert W.shape == (13, 6) and not W[0].any()
    np.testing.assert_array_equal(np.abs(W[1:]).sum(axis=1), [30.0] * 6 + [5.0] * 6)
    assert candidate_wrenches(30.0, 0.0).shape == (7, 6)
    with pytest.raises(ArgumentError, match="wrench_Nm must be a finite number >= 0"):
        candidate_wrenches(30.0, -1.0)


def test_feasible_loads_respect_both_robots_torque_limits():
    setup = leg_setup(model={"compliance": True})
    q, a = _reachable(setup, 60, seed=3)
    W = candidate_wrenches(150.0, 45.0)  # 45 N·m about the flange's z exceeds a7's 0.8 x 40 N·m
    ok = feasible_loads(setup, q, a, W, margin=0.2)
    for c in range(len(W)):
        w = np.broadcast_to(W[c], (len(q), 6))
        limb = joint_torques(setup.chain, q, setup.base.T_nominal, setup.tool.T_nominal, w, "tool")
        arm = joint_torques(setup.measurer, a, np.eye(4), np.eye(4), w, "tool")
        expected = np.all(np.abs(limb) <= 80.0, axis=1) & np.all(
            np.abs(arm) <= 0.8 * np.array([320, 320, 176, 176, 110, 40, 40]), axis=1
        )
        np.testing.assert_array_equal(ok[:, c], expected)
    assert ok[:, 0].all() and not ok[:, 11].any() and not ok[:, 12].any()  # ± moment about the tool z
    assert 0 < ok.sum() < ok.size


def test_the_load_plan_determines_every_compliance_better_than_one_load_direction():
    setup = leg_setup(model={"compliance": True})
    q, a = _reachable(setup, 80, seed=5)
    W = candidate_wrenches(40.0, 8.0)
    ok = feasible_loads(setup, q, a, W)
    design = build_problem(setup, PoseSet(setup.chain.joint_names, q[:1]))
    plan = plan_loads(design, q, ok, W, 30)
    std = plan.compliance_std()
    assert plan.pose_index.shape == (30,) and np.isfinite(std).all()
    assert all(
        ok[i, np.flatnonzero((W == w).all(axis=1))[0]]
        for i, w in zip(plan.pose_index, plan.wrench_tool, strict=True)
    )
    T = setup.base.T_nominal @ fk(setup.chain, q[:30]) @ setup.tool.T_nominal
    one = np.concatenate([T[:, :3, 2] * 40.0, np.zeros((30, 3))], axis=1)  # +z of the tool, 40 N
    single = predicted_std(loaded_problem(design, q[:30], one), "compliance")
    assert np.sqrt(np.mean(std**2)) < np.sqrt(np.mean(np.nan_to_num(single, nan=np.inf) ** 2))
    with pytest.raises(ArgumentError, match="needs compliance parameters"):
        plan_loads(build_problem(leg_setup(), PoseSet(setup.chain.joint_names, q[:1])), q, ok, W, 30)


def test_plan_with_loads_writes_wrench_rows_that_simulate_and_calibrate_use(tmp_path):
    import optcal.app as jobs
    from optcal.app.setup_loading import parse_setup
    from optcal.synthetic.simulation import Truth
    from tests.helpers import leg_raw

    raw = leg_raw(model={"compliance": True})
    raw["plan"] = {**raw.get("plan", {}), "wrench_N": 40.0, "wrench_Nm": 8.0, "n_loads": 24}
    setup = parse_setup(raw, "<loads>")
    planned = jobs.plan(setup, 16, pool=500, seed=1)
    files = planned.files()
    rows = files["plan.csv"].splitlines()
    assert rows[0].split(",")[-6:] == ["fx", "fy", "fz", "mx", "my", "mz"]
    if "measure" in rows[0].split(","):  # the session's via-poses (measure 0) are not measured rows
        k = rows[0].split(",").index("measure")
        rows = [r for r in rows if r.split(",")[k] != "0"]
    assert len(rows) == 1 + 16 + 24
    labels = [r.split(",")[0] for r in rows[1:]]
    assert [lab for lab in labels if "." not in lab] == [
        str(i) for i in range(1, 17)
    ]  # every pose unloaded once
    doc = planned.to_json()["loads"]
    assert doc["n_rows"] == 40 and doc["n_loaded"] == 24 and doc["wrench_frame"] == "world"
    assert all(v is not None for v in doc["predicted_compliance_std"].values())
    poses = planned.poses
    assert poses.wrench.shape == (40, 6) and np.count_nonzero(np.any(poses.wrench != 0, axis=1)) == 24
    truth = Truth(
        np.deg2rad([0.0, 0.3, -0.2, 2.0, -1.0, 0.0]),
        setup.base.T_nominal,
        setup.tool.T_nominal,
        compliance=np.full(6, 1e-4),
    )
    cal = jobs.calibrate(setup, jobs.simulate(setup, planned, truth=truth, seed=2))
    comp = cal.result.problem.parameters.group_indices("compliance")
    assert cal.converged and np.all(np.abs(cal.result.x[comp] - 1e-4) < 5 * cal.result.std[comp])
    with pytest.raises(Exception, match=r"\[plan\] wrench_N plan loads .* set \[model\] compliance = true"):
        parse_setup(leg_raw(plan={"wrench_N": 40.0}), "<no compliance>")


def test_the_test_pose_criterion_lowers_the_predicted_error_under_the_test_load():
    """G: mean predicted tool-position variance at user test poses under a user test wrench."""
    setup = leg_setup(model={"compliance": True})
    q, a = _reachable(setup, 80, seed=6)
    W = candidate_wrenches(40.0, 8.0)
    ok = feasible_loads(setup, q, a, W)
    design = build_problem(setup, PoseSet(setup.chain.joint_names, q[:1]))
    q_test = random_poses(setup, 10, seed=7).q_rad
    w_test = np.tile([0.0, 0.0, -60.0, 0.0, 0.0, 0.0], (10, 1))  # 60 N down at the foot, world frame
    test = loaded_problem(design, q_test, w_test)
    by_d = plan_loads(design, q, ok, W, 30)
    by_g = plan_loads(design, q, ok, W, 30, test_problem=test)
    assert by_g.criterion == "G" and by_g.test_problem is test
    g_std = by_g.test_position_std_m()
    d_std = dataclasses.replace(by_d, test_problem=test).test_position_std_m()
    assert g_std.shape == (10,) and np.all(np.isfinite(g_std))
    assert np.mean(g_std**2) < np.mean(d_std**2)
    # the criterion is what it says: B C Bᵀ of the test rows' position blocks, per axis
    ident = analyse_identifiability(by_g.problem)
    est = np.flatnonzero(ident.estimated)
    J = by_g.problem.jacobian(by_g.problem.zero())[:, est]
    B = test.pose_jacobians(test.zero())[0][:3][:, est] * setup.noise.sigma_position_m
    np.testing.assert_allclose(g_std[0], np.sqrt(np.trace(B @ np.linalg.inv(J.T @ J) @ B.T) / 3), rtol=1e-10)
