"""Issue 4: candidates, the shared workspace, plans with a certificate, baselines, order, files."""

import csv
import io
import json

import numpy as np
import pytest

from optcal.app.cli import main
from optcal.files.setup_file import read_setup_file
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import inverse_transform
from optcal.planners.plan.plan_files import plan_csv
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.plan.session_plan import plan_session
from optcal.planners.pool.candidates import candidate_pool
from optcal.planners.pool.shared_workspace import shared_workspace
from optcal.planners.session.travel_order import path_length, travel_order
from tests.fixture_cache import cached
from tests.helpers import EXAMPLE

pytestmark = pytest.mark.xdist_group("planner")  # its module fixture built once (--dist loadgroup)


@pytest.fixture(scope="module")
def setup():
    return read_setup_file(EXAMPLE)


@pytest.fixture(scope="module")
def small_plan(setup, pytestconfig):
    # kept between runs: tests/fixture_cache.py
    return cached(pytestconfig, "test_planner.small_plan",
                  lambda: plan_session(setup, 20, pool_size=1500, seed=1, sweep=(18, 21)))


def test_candidates_are_reproducible_inside_the_margin_and_biased_to_the_limits(setup):
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    margin = np.deg2rad(2.0)
    q, source = candidate_pool(lo, hi, 5000, margin, seed=3)
    q2, _ = candidate_pool(lo, hi, 5000, margin, seed=3)
    np.testing.assert_array_equal(q, q2)
    assert np.all(q >= lo + margin - 1e-12) and np.all(q <= hi - margin + 1e-12)
    at_limit = np.isclose(q, lo + margin) | np.isclose(q, hi - margin)
    assert np.all(at_limit[source == "corners"])
    assert at_limit.mean() > 0.25  # far more than a uniform pool (0)
    assert len(np.unique(q, axis=0)) == len(q)  # no configuration twice (faces never repeat a corner)
    assert at_limit[source == "corners"].all(axis=1).sum() == (source == "corners").sum()
    assert not at_limit[source == "faces"].all(axis=1).any()
    big, big_source = candidate_pool(np.zeros(12), np.ones(12), 20000, 0.0, seed=1)  # 2^12 > 1000 corners
    assert len(np.unique(big[big_source == "corners"], axis=0)) == (big_source == "corners").sum()
    with pytest.raises(ValueError, match="no range"):
        candidate_pool(lo, hi, 10, margin_rad=1.0)


def test_feasible_candidates_are_reachable_within_the_margin_and_clear(setup):
    q, _ = candidate_pool(
        setup.chain.lower_rad, setup.chain.upper_rad, 2000, plan_settings(setup).joint_margin_rad, seed=0
    )
    feas = shared_workspace(setup, q)
    ok = feas.ok
    assert 0.2 < ok.mean() < 0.9
    arm = setup.measurer
    qa = feas.q_measurer_rad[ok]
    m = plan_settings(setup).measurer_margin_rad
    assert np.all(qa >= arm.lower_rad + m - 1e-9) and np.all(qa <= arm.upper_rad - m + 1e-9)
    T_target = (
        setup.base.T_nominal
        @ fk(setup.chain, q[ok])
        @ setup.tool.T_nominal
        @ inverse_transform(plan_settings(setup).T_flange_tcp)
    )
    np.testing.assert_allclose(fk(arm, qa), T_target, atol=1e-9)
    assert np.all(feas.clearance_m[ok] >= plan_settings(setup).clearance_m)
    assert set(feas.counts()) <= {
        "ok",
        "out of reach",
        "joint limits",
        "leg-measurer clearance",
        "obstacle clearance",
    }


def test_an_obstacle_removes_candidates(setup, tmp_path):
    text = EXAMPLE.read_text() + (
        '\n[[plan.obstacles]]\nname = "table"\na_m = [0.2, -1.0, 0.35]\nb_m = [0.2, 1.0, 0.35]\nradius_m = 0.1\n'
    )
    (tmp_path / "s.toml").write_text(text)
    with_table = read_setup_file(tmp_path / "s.toml")
    q, _ = candidate_pool(
        setup.chain.lower_rad, setup.chain.upper_rad, 1000, plan_settings(setup).joint_margin_rad, seed=0
    )
    a, b = shared_workspace(setup, q), shared_workspace(with_table, q)
    assert b.ok.sum() < a.ok.sum() and np.all(~b.ok | a.ok)
    assert b.counts().get("obstacle clearance", 0) > 0


def test_plan_is_certified_and_beats_the_baselines(small_plan):
    doc = small_plan.to_json()
    eff = doc["D_efficiency"]
    assert 0.9 < eff <= 1.0
    assert doc["plan"]["D_log_det"] <= doc["bound"]["D_log_det_upper"]
    random = doc["baselines"]["random"]
    assert random["D_efficiency"] < eff
    assert "paper recipe" in doc["baselines"]
    for name, std in doc["predicted_std"].items():
        assert std is None or std <= random["predicted_std"][name] * 1.5, name
    assert doc["pool"]["feasible"] > 20 and doc["pool"]["failed"]
    # the sweep is non-increasing in every parameter (nested greedy designs)
    for name, values in doc["sweep"]["predicted_std"].items():
        assert np.all(np.diff(values) <= 1e-12), name
    assert doc["sweep"]["sizes"] == list(range(18, 22))


def test_measuring_order_starts_near_the_centre_and_shortens_travel(small_plan, setup):
    centre = (setup.chain.lower_rad + setup.chain.upper_rad) / 2
    t = small_plan.travel
    assert t.measuring_order_rad <= t.selection_order_rad
    first = np.abs(small_plan.q_rad - centre).max(axis=1)
    assert np.argmin(first) == 0  # the session starts at the pose nearest the centre (no home_deg given)
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (30, 4))
    order = travel_order(q, np.zeros(4))
    assert sorted(order) == list(range(30))
    assert path_length(q[order], np.zeros(4)) < path_length(q, np.zeros(4))


def test_plan_csv_is_a_pose_list_with_measurer_joints_and_predicted_pose(small_plan, setup):
    rows = list(csv.DictReader(io.StringIO(plan_csv(small_plan))))
    assert len(rows) == 20
    assert list(rows[0])[:7] == ["pose", "q1", "q2", "q3", "q4", "q5", "q6"]
    assert {"a1", "a7", "pred_x", "pred_c"} <= set(rows[0])
    q_deg = np.array([[float(r[j]) for j in setup.chain.joint_names] for r in rows])
    np.testing.assert_allclose(np.deg2rad(q_deg), small_plan.q_rad, atol=1e-12)


def test_plan_then_simulate_then_calibrate_from_the_command_line(tmp_path, capsys):
    rc = main(
        # the session's chaining has tests of its own (test_session.py): here the files' round trip
        ["plan", "--setup", str(EXAMPLE), "--poses", "24", "--pool", "1000", "--no-session", "--out", str(tmp_path / "p")]
    )
    assert rc == 0
    assert "D-efficiency" in capsys.readouterr().out
    doc = json.loads((tmp_path / "p" / "plan.json").read_text())
    assert doc["schema"] == "optcal.plan/2" and doc["n_poses"] == 24
    truth = EXAMPLE.parent / "truth.toml"
    assert (
        main(
            [
                "simulate",
                "--setup",
                str(EXAMPLE),
                "--plan",
                str(tmp_path / "p" / "plan.csv"),
                "--truth",
                str(truth),
                "--out",
                str(tmp_path / "m.csv"),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "calibrate",
                "--setup",
                str(EXAMPLE),
                "--data",
                str(tmp_path / "m.csv"),
                "--out",
                str(tmp_path / "c"),
            ]
        )
        == 0
    )


def test_plan_bad_input_exits_2(tmp_path, capsys):
    rc = main(
        ["plan", "--setup", str(EXAMPLE), "--poses", "10", "--criterion", "G", "--out", str(tmp_path / "p")]
    )
    assert rc == 2 and "needs --test-poses" in capsys.readouterr().err
    rc = main(
        ["plan", "--setup", str(EXAMPLE), "--poses", "10", "--sweep", "9-20", "--out", str(tmp_path / "p")]
    )
    assert rc == 2 and "--sweep must be MIN:MAX" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()


def test_the_torch_backend_plans_the_same_session(setup):
    pytest.importorskip("torch")
    a = plan_session(setup, 12, pool_size=600, seed=5, backend="numpy")
    b = plan_session(setup, 12, pool_size=600, seed=5, backend="torch")
    assert a.pool.backend == "numpy" and b.pool.backend == "torch"
    np.testing.assert_array_equal(a.plan.indices, b.plan.indices)
    np.testing.assert_allclose(a.plan.log_det, b.plan.log_det, rtol=1e-10)


def test_selection_does_not_depend_on_the_pool_order(setup):
    from optcal.planners.design.fedorov_exchange import exchange
    from optcal.planners.design.greedy_design import greedy

    q, _ = candidate_pool(
        setup.chain.lower_rad, setup.chain.upper_rad, 1500, plan_settings(setup).joint_margin_rad, seed=2
    )
    feas = shared_workspace(setup, q)
    from optcal.planners.plan.plan_design import design_problem

    problem = design_problem(setup, q[feas.ok])
    est = [i for i, n in enumerate(setup.parameters.names) if n not in ("offset.q1", "offset.q6")]
    blocks = problem.pose_jacobians(problem.zero())[:, :, est]
    perm = np.random.default_rng(0).permutation(blocks.shape[0])
    a = exchange(blocks, greedy(blocks, 15))
    b = perm[exchange(blocks[perm], greedy(blocks[perm], 15))]
    # the pool repeats some corners: compare the chosen configurations, not their row numbers
    qa = {tuple(np.round(r, 12)) for r in q[feas.ok][a]}
    qb = {tuple(np.round(r, 12)) for r in q[feas.ok][b]}
    assert qa == qb


def test_a_manipulability_floor_keeps_the_measurer_away_from_singularities(setup, tmp_path):
    (tmp_path / "s.toml").write_text(EXAMPLE.read_text() + "\n[plan]\nmin_manipulability = 0.05\n")
    floored = read_setup_file(tmp_path / "s.toml")
    q, _ = candidate_pool(
        setup.chain.lower_rad, setup.chain.upper_rad, 1000, plan_settings(setup).joint_margin_rad, seed=0
    )
    a, b = shared_workspace(setup, q), shared_workspace(floored, q)
    assert 0 < b.ok.sum() < a.ok.sum() and np.all(~b.ok | a.ok)
    # every pose the floor removes is named a singularity (it is checked before the clearance)
    assert b.counts().get("singularity", 0) >= a.ok.sum() - b.ok.sum() > 0
    from optcal.kinematics.forward_kinematics import fk_jacobian

    Jb = fk_jacobian(setup.measurer, b.q_measurer_rad[b.ok])[1]
    assert np.all(np.sqrt(np.linalg.det(Jb @ np.swapaxes(Jb, 1, 2))) >= 0.05)


def test_a_measurer_outside_the_closed_form_class_plans_through_the_numeric_ik(tmp_path):
    """An iiwa with a 20 mm offset at a6 (no spherical wrist): `optcal plan` says the numeric
    IK was used, and every planned a1..a7 puts that arm's flange on the planned foot pose."""
    from optcal.models import MODELS, model_path

    urdf = model_path(MODELS["iiwa14"]).read_text()
    offset = urdf.replace(
        '<origin xyz="0 0 0.2155" rpy="0 0 0"/><axis xyz="0 1 0"/>',
        '<origin xyz="0.02 0 0.2155" rpy="0 0 0"/><axis xyz="0 1 0"/>',
    )
    assert offset != urdf
    (tmp_path / "offset_iiwa.urdf").write_text(offset)
    text = EXAMPLE.read_text().replace(
        'measurer = "iiwa14"',
        'measurer = { urdf = "offset_iiwa.urdf", base_link = "iiwa_link_0", tip_link = "iiwa_flange" }',
    )
    (tmp_path / "s.toml").write_text(text)
    setup = read_setup_file(tmp_path / "s.toml")
    plan = plan_session(setup, 12, pool_size=400, seed=1)
    assert plan.pool.reachability == "numeric"
    T_flange = setup.base.T_nominal @ fk(setup.chain, plan.q_rad) @ setup.tool.T_nominal
    F = fk(setup.measurer, plan.q_measurer_rad)
    np.testing.assert_allclose(F, T_flange, atol=1e-6)
    lo, hi = setup.measurer.lower_rad, setup.measurer.upper_rad
    margin = plan_settings(setup).measurer_margin_rad
    assert np.all((plan.q_measurer_rad >= lo + margin - 1e-12) & (plan.q_measurer_rad <= hi - margin + 1e-12))
