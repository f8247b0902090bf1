"""Issue 6: predicted precision against Monte Carlo, leverage, poses to add, score = plan."""

import numpy as np
import pytest

from optcal.files.measurement_file import read_poses
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import read_setup_file, setup_from_tables
from optcal.identification.problem_from_setup import build_problem
from optcal.planners.plan.session_plan import plan_session
from optcal.planners.scoring.dataset_score import score_dataset
from optcal.synthetic.monte_carlo import monte_carlo
from tests.fixture_cache import cached
from tests.helpers import EXAMPLE, leg_raw, random_poses


@pytest.fixture(scope="module")
def setup():
    return read_setup_file(EXAMPLE)


def test_predicted_std_matches_a_monte_carlo_of_500_runs_within_15_percent(setup):
    poses = read_poses(EXAMPLE.parent / "plan.csv", setup.chain.joint_names)
    mc = monte_carlo(build_problem(setup, poses), 500, seed=3)
    assert mc.n_converged == 500
    np.testing.assert_allclose(mc.empirical_std / mc.predicted_std, 1.0, atol=0.15)


def test_score_of_a_plan_reports_the_plans_criteria(setup, pytestconfig):
    # the plan kept between runs (tests/fixture_cache.py); the score of its poses computed every run
    plan = cached(pytestconfig, "test_score.plan", lambda: plan_session(setup, 20, pool_size=1000, seed=2))
    poses = PoseSet(setup.chain.joint_names, plan.q_rad, labels=tuple(str(i + 1) for i in range(20)))
    doc = score_dataset(setup, poses, pool_size=1000, seed=2, compare_plan=True).to_json()
    ours, theirs = doc["criteria"], plan.plan.observability.to_json()
    for key in ("O1", "O2", "O3", "O4", "condition_number", "D_log_det", "A_trace_inverse"):
        np.testing.assert_allclose(ours[key], theirs[key], rtol=1e-9, err_msg=key)
    for name, value in plan.plan.predicted_std.items():
        np.testing.assert_allclose(doc["predicted_std"][name], value, rtol=1e-9)
    # the same pool and selection: the plan is (close to) the optimised plan of its size
    assert doc["d_efficiency"]["vs_optimised_plan"] == pytest.approx(1.0, abs=2e-3)
    assert doc["data"]["in_shared_workspace"] == 20


def test_leverage_ranks_poses_by_what_removing_them_costs(setup):
    poses = random_poses(setup, 25, seed=4)
    doc = score_dataset(setup, poses, pool_size=1000).to_json()
    problem = build_problem(setup, poses)
    est = [i for i, n in enumerate(setup.parameters.names) if doc["predicted_std"][n] is not None]

    def logdet(index):
        J = problem.subset(index).data_jacobian(problem.zero())[:, est]
        return np.linalg.slogdet(J.T @ J)[1]

    full = logdet(np.arange(25))
    drops = {poses.labels[i]: full - logdet(np.delete(np.arange(25), i)) for i in range(25)}
    top = doc["leverage"][0]["pose"]
    assert max(drops, key=drops.get) == top
    for entry in doc["leverage"]:
        np.testing.assert_allclose(entry["log_det_drop"], drops[entry["pose"]], rtol=1e-8)


def test_poses_to_add_raise_log_det_by_what_they_claim(setup):
    poses = random_poses(setup, 20, seed=5)
    score = score_dataset(setup, poses, add=4, pool_size=2000)
    doc = score.to_json()
    assert score.add.q_rad.shape == (4, 6)
    before = {n: v for n, v in doc["predicted_std"].items() if v is not None}
    after = doc["add"]["predicted_std_after"]
    problem = build_problem(
        setup, PoseSet(setup.chain.joint_names, np.vstack([poses.q_rad, score.add.q_rad]))
    )
    est = [i for i, n in enumerate(setup.parameters.names) if n in before]
    J = problem.data_jacobian(problem.zero())[:, est]
    C = np.linalg.inv(J.T @ J)
    for j, i in enumerate(est):
        name = setup.parameters[i].name
        scale = setup.parameters[i].to_display
        np.testing.assert_allclose(after[name], np.sqrt(C[j, j]) * scale, rtol=1e-8)
        assert after[name] <= before[name] + 1e-12


def test_a_tiny_dataset_scores_with_indispensable_poses_and_valid_json(setup, tmp_path):
    from optcal.files.atomic_write import json_text

    poses = read_poses(EXAMPLE.parent / "plan.csv", setup.chain.joint_names).subset([0, 1, 2])
    doc = score_dataset(setup, poses, pool_size=500).to_json()
    json_text(doc)  # refuses NaN and inf
    assert all(e["log_det_drop"] is None and "indispensable" in e["parameter"] for e in doc["leverage"])


def test_poses_to_add_without_a_measurer_stay_within_the_limits_and_say_so():
    raw = leg_raw()
    raw.pop("measurer")
    setup = setup_from_tables(raw, "<no measurer>")
    poses = random_poses(setup, 12, seed=4)
    score = score_dataset(setup, poses, add=3, pool_size=500)
    add = score.add
    assert add.q_rad.shape == (3, 6) and add.q_measurer_rad.shape == (3, 0)
    assert np.all(add.q_rad >= setup.chain.lower_rad) and np.all(add.q_rad <= setup.chain.upper_rad)
    assert "NOT checked" in score.add_note and score.efficiency is None
    before, after = score.predicted_std, add.predicted_std_after
    assert all(after[n] < before[n] for n in before if before[n] is not None)


def test_the_score_imports_neither_the_solvers_nor_scipy_stats():
    # issue 28: scipy.optimize (the solvers: for measurement files and --monte-carlo), scipy.special
    # (the noise and outlier tests of measurements) and scipy.stats (0.3-0.6 s each) are imported
    # only by what needs them; the candidate pool's Sobol' points are numpy's
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import optcal.app.score_job, optcal.planners.scoring.dataset_score, optcal.planners.plan.plan_design\n"
        "from optcal.planners.pool.candidates import candidate_pool\n"
        "candidate_pool([0.0] * 6, [1.0] * 6, 2000)\n"
        "print(sorted(m for m in ('scipy.optimize', 'scipy.special', 'scipy.stats', 'cvxpy') if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.splitlines()[-1] == "[]"
