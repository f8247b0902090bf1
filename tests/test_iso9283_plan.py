"""optcal plan --iso9283 (issue 27): the standard's cube, P1-P5 and cycles, planned in the shared workspace."""

from __future__ import annotations

import numpy as np
import pytest

import optcal
from optcal.app.cli import _parser
from optcal.files.measurement_file import parse_poses
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.plan.iso9283_plan import CYCLE_ORDER, _offsets, _reach, _targets
from optcal.planners.pool.shared_workspace import shared_workspace
from optcal.results.iso9283 import cycle_groups
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import leg_setup, random_poses, truth_away


@pytest.fixture(scope="module")
def iso():
    """Two cycles from one centre, clearance checks off: the geometry and the chaining, fast."""
    setup = leg_setup(plan={"clearance_mm": 0.0})
    return setup, optcal.plan_iso9283(setup, cycles=2, centres=1)


def test_the_poses_are_the_standards_on_a_diagonal_plane(iso):
    setup, job = iso
    p = job.plan
    R_wb = setup.base.T_nominal[:3, :3]
    d = (p.T_world_tool[:, :3, 3] - p.centre_world_m) @ R_wb  # in the limb's base axes
    np.testing.assert_allclose(d[0], 0.0, atol=1e-12)  # P1 at the centre
    np.testing.assert_allclose(np.linalg.norm(d[1:], axis=1), 0.8 * p.edge_m * np.sqrt(3) / 2, rtol=1e-12)
    axis, rise = p.plane
    u = np.eye(3)["xy".index(axis)]
    v = np.eye(3)[1 - "xy".index(axis)]
    normal = np.cross(u, v + rise * np.eye(3)[2])
    np.testing.assert_allclose(d[1:] @ normal, 0.0, atol=1e-12)  # on the diagonal plane
    corners = (p.corners_world_m - p.centre_world_m) @ R_wb
    np.testing.assert_allclose(np.abs(corners), p.edge_m / 2, rtol=1e-12)
    # one orientation, the nominal model's pose at the joints, every configuration feasible
    np.testing.assert_allclose(p.T_world_tool[:, :3, :3], np.broadcast_to(p.T_world_tool[0, :3, :3], (5, 3, 3)), atol=1e-12)
    T = setup.base.T_nominal @ fk(setup.chain, p.q_rad) @ setup.tool.T_nominal
    np.testing.assert_allclose(T, p.T_world_tool, atol=1e-9)
    assert shared_workspace(setup, np.vstack([p.q_rad, p.q_corners_rad])).ok.all()
    assert p.edge_m > 0.02


def test_the_cube_is_the_largest_found(iso):
    """A cube 5 % larger around the same centre, on the same plane, no longer fits."""
    setup, job = iso
    p = job.plan
    T_centre = p.T_world_tool[0]
    _, ok = _reach(setup, np.repeat(p.q_rad[:1], 13, axis=0), _targets(setup, T_centre, p.plane, 1.05 * p.edge_m))
    assert not ok.all()
    assert _offsets(p.plane, 1.0).shape == (13, 3)


def test_the_cycles_are_chained_and_read_back_as_cycles(iso):
    setup, job = iso
    p = job.plan
    assert p.labels == CYCLE_ORDER * 2 and list(p.cycle) == [1] * 5 + [2] * 5
    np.testing.assert_allclose(p.session.home_rad, p.q_rad[0])  # the session starts at P1
    np.testing.assert_allclose(p.session.q_rad, p.order_q_rad)
    files = job.files()
    assert {"plan.csv", "plan.json", "session.csv", "leg_trajectory.yaml", "measurements_template.csv"} <= set(files)
    plan = parse_poses(files["plan.csv"], setup.chain.joint_names)
    np.testing.assert_allclose(plan.q_rad, p.order_q_rad, atol=1e-12)
    groups = cycle_groups(plan)
    assert groups.labels == ("P1", "P2", "P3", "P4", "P5") and list(groups.cycle_index) == [0] * 5 + [1] * 5
    # measured (simulated) and validated: the ISO figures of P1..P5
    truth = truth_away(setup, mm=2.0, deg=0.3)
    cal = optcal.calibrate(setup, simulate_measurements(setup, random_poses(setup, 30, seed=1), truth, seed=2))
    v = optcal.validate(setup, cal, simulate_measurements(setup, plan, truth, seed=3)).result
    rr = v.case("calibrated_reregistered")
    assert [f.label for f in rr.iso.poses] == ["P1", "P2", "P3", "P4", "P5"]
    # five poses in a small cube at one orientation barely determine base and tool: said, not hidden
    assert rr.frames_determined(v.sigma_position_mm, v.sigma_orientation_deg) is False
    assert job.to_json()["n_measurements"] == 10


def test_the_command_line_takes_iso9283_and_cycles():
    args = _parser().parse_args(["plan", "--setup", "s.toml", "--iso9283", "--cycles", "30", "--out", "o"])
    assert args.iso9283 and args.cycles == 30 and args.poses is None
    with pytest.raises(optcal.ArgumentError, match="cycles must be a whole number of cycles"):
        optcal.plan_iso9283(leg_setup(), cycles=1)
