"""Issue 3: the two-step baseline, no initial guess, outliers, the calibrated model out."""

import numpy as np
import pinocchio as pin
import pytest

from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import setup_from_tables
from optcal.identification.problem_from_setup import build_problem
from optcal.results.calibrated_model import calibrated_urdf, offsets_csv
from optcal.solvers import solve_lm, solve_two_step
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import simulate_measurements, true_poses
from tests.helpers import datum_truth, leg_raw, leg_setup, random_poses, truth_away, truth_vector


def test_two_step_recovers_noise_free_data_and_keeps_the_q1_q6_echo_apart():
    setup = leg_setup()
    truth = truth_away(setup)
    poses = random_poses(setup, 40)
    exact = PoseSet(poses.joint_names, poses.q_rad, true_poses(setup, poses.q_rad, truth), True)
    result = solve_two_step(build_problem(setup, exact))
    assert result.converged
    x_true = truth_vector(setup, *datum_truth(setup, truth))
    np.testing.assert_allclose(result.x, x_true, atol=1e-9)  # folded onto optcal's datum
    doc = result.to_json()
    for joint in ("q1", "q6"):
        assert doc["offsets"][joint] == {
            "value_deg": 0.0,
            "std_deg": None,
            "identifiable": False,
            "determined_by": "convention",
        }
    # what the sub-steps "estimated" for them is kept apart: not the truth, an echo of the start
    echoed = doc["two_step"]["offsets_as_iterated_deg"]
    assert set(echoed) == {"q1", "q6"}
    assert abs(echoed["q6"] - np.rad2deg(truth.offsets_rad[5])) > 0.1
    assert result.after.position_mm.max() < 1e-6


def test_two_step_and_lm_agree_within_the_two_step_std_and_its_std_is_honest():
    """60 seeds. The two-step of every seed in one batch (:func:`solve_fixed_points` from the truth,
    its covariance and valley as :func:`solve_two_step` reports them: held equal here on three
    seeds and in tests/test_two_step.py); lm from the truth (the same estimate, fewer evaluations)."""
    from optcal.identification.identifiability import analyse_identifiability
    from optcal.solvers.two_step_equations import fixed_point_covariance, solve_fixed_points
    from optcal.solvers.two_step_valley import valley_covariances

    setup = leg_setup()
    truth = truth_away(setup)
    poses = random_poses(setup, 48, seed=3)
    x_true = truth_vector(setup, *datum_truth(setup, truth))
    problems = [build_problem(setup, simulate_measurements(setup, poses, truth, seed=seed)) for seed in range(60)]
    ident = analyse_identifiability(problems[0])
    own = np.flatnonzero(ident.estimated)
    assert own.size == 16  # everything lm determines, on the same datum
    T = np.stack([p.T_world_tool_measured for p in problems])
    X, ok = solve_fixed_points(problems[0], T, own, x0=x_true, tol=1e-10)
    assert ok.all()
    C = fixed_point_covariance(problems[0], X, T, own)[:, own[:, None], own[None, :]]
    std = np.sqrt(np.stack([np.diag(v.covariance) for v in valley_covariances(problems[0], X, own, C)]))
    for seed in range(3):  # the batch is the solver: its estimate and its own stds
        two = solve_two_step(problems[seed])
        assert two.converged and two.std_kind == "two_step_own"
        np.testing.assert_allclose(two.x, X[seed], atol=1e-9)
        np.testing.assert_allclose(two.std[own], std[seed], rtol=1e-6)
        # the joint problem's (Cramér-Rao) stds are kept alongside and are never larger
        joint = two.to_json()["two_step"]["joint_problem_std"]
        assert joint["offset.q5"] <= np.rad2deg(two.std_of("offset.q5")) + 1e-12
    lm = np.stack([solve_lm(p, ident, x0=x_true).x for p in problems])
    diff = (X - lm)[:, own] / std
    err = (X - x_true)[:, own] / std
    # lm is the efficient estimator: the two differ by less than the two-step's own std
    assert np.all(np.sqrt(np.mean(diff**2, axis=0)) < 1.1)
    # the two-step's own std is honest (60 runs: the RMS of N(0,1) lies within ±0.3 at > 4 sd)
    np.testing.assert_allclose(np.sqrt(np.mean(err**2, axis=0)), 1.0, atol=0.3)


@pytest.mark.parametrize("orientation", [True, False])
@pytest.mark.parametrize("omit", [("base", "tool"), ("base",), ("tool",)])
def test_no_initial_guess_gives_the_same_estimate_as_a_good_nominal(omit, orientation):
    setup = leg_setup()
    truth = truth_away(setup, mm=20.0, deg=5.0)
    meas = simulate_measurements(
        setup, random_poses(setup, 64, seed=2), truth, seed=4, orientation=orientation
    )
    ref = solve_calibration(setup, meas)
    raw = leg_raw()
    for group in omit:
        del raw[group]
    bare = setup_from_tables(raw)
    result = solve_calibration(bare, meas)
    assert (
        result.converged
        and "zero offsets" in result.start
        and "nominal" not in result.start.split(";")[0][:12]
    )
    est = ref.identifiability.estimated
    np.testing.assert_allclose(result.x[:6][est[:6]], ref.x[:6][est[:6]], atol=1e-6)
    T_ref, T = ref.frames(), result.frames()
    np.testing.assert_allclose(T[0], T_ref[0], atol=1e-6)
    if orientation:
        np.testing.assert_allclose(T[1], T_ref[1], atol=1e-6)
    else:  # position-only: the tool orientation is not determined, its origin is
        np.testing.assert_allclose(T[1][:3, 3], T_ref[1][:3, 3], atol=1e-6)


def _with_outliers(meas, idx, mm=10.0, seed=1):
    rng = np.random.default_rng(seed)
    T = meas.T_world_tool.copy()
    for i in idx:
        d = rng.normal(size=3)
        T[i, :3, 3] += d / np.linalg.norm(d) * mm / 1000
    return PoseSet(meas.joint_names, meas.q_rad, T, True, meas.labels)


@pytest.mark.parametrize("loss", ["huber", "soft_l1", "cauchy"])
def test_robust_loss_resists_three_10mm_outliers_and_lists_them(loss):
    setup = leg_setup()
    meas = simulate_measurements(setup, random_poses(setup, 64, seed=8), truth_away(setup), seed=2)
    clean = solve_calibration(setup, meas)
    bad = _with_outliers(meas, [5, 20, 40])
    robust = solve_calibration(setup, bad, loss=loss)
    est = clean.identifiability.estimated
    assert robust.converged
    assert np.all(np.abs((robust.x - clean.x)[est]) < 2 * clean.std[est])
    assert sorted(o.pose for o in robust.outlier_poses()) == ["21", "41", "6"]
    plain = solve_calibration(setup, bad)
    assert {"21", "41", "6"} <= {o.pose for o in plain.outlier_poses()}  # flagged all the same
    assert np.any(np.abs((plain.x - clean.x)[est]) > 2 * clean.std[est])  # and they do pull
    assert clean.outlier_poses() == []


def test_calibrated_urdf_reproduces_the_calibrated_fk(tmp_path):
    setup = leg_setup()
    truth = truth_away(setup)
    poses = random_poses(setup, 40)
    result = solve_calibration(setup, simulate_measurements(setup, poses, truth))
    T_wb, T_ft = result.frames()
    offsets = result.x[:6] + np.deg2rad([0.7, 0, 0, 0, 0, -0.4])  # non-zero everywhere
    (tmp_path / "c.urdf").write_text(calibrated_urdf(setup.chain, T_wb, T_ft, offsets))
    model = pin.buildModelFromUrdf(str(tmp_path / "c.urdf"))
    data = model.createData()
    tool = model.getFrameId("tool")
    x = result.x.copy()
    x[:6] = offsets
    expected = result.problem.predict(x)
    for i, q in enumerate(poses.q_rad):
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(data.oMf[tool].homogeneous, expected[i], atol=1e-9)
    text = offsets_csv(result)
    assert text.splitlines()[0] == "joint,offset_deg,std_deg,determined_by"
    assert text.splitlines()[1].startswith("q1,0.0,,convention")
