"""Issue 19: the two-step baseline's fixed point, its own covariance, spurious fixed points, std kinds."""

import json
from pathlib import Path

import numpy as np
import pytest

from optcal.app.cli import main
from optcal.app.summary import calibration_summary
from optcal.files.measurement_file import write_measurements
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.kinematics.rigid_motion import exp_so3
from optcal.reports.calibration_report import render_calibration_report
from optcal.results.calibration_result import STD_KINDS
from optcal.solvers import solve_lm, solve_two_step
from optcal.solvers.calibration import solve_calibration
from optcal.solvers.two_step_equations import (
    fixed_point_covariance,
    fixed_point_equations,
    fixed_point_sensitivity,
    solve_fixed_points,
)
from optcal.solvers.two_step_valley import valley_covariance
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import corner_session, datum_truth, leg_setup, random_poses, truth_away, truth_vector

ROOT_EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _corner_session(seed: int):
    """The issue's recipe (:func:`tests.helpers.corner_session`), noise 0.15 mm / 0.01 deg."""
    setup, truth, poses = corner_session(seed)
    return setup, truth, simulate_measurements(setup, poses, truth, seed=seed)


def _session(n_poses=24, seed=0):
    setup = leg_setup()
    truth = truth_away(setup)
    problem = build_problem(
        setup, simulate_measurements(setup, random_poses(setup, n_poses, seed=3), truth, seed)
    )
    return setup, truth, problem


def test_the_fixed_point_solves_the_estimating_equations_and_their_noise_derivative_is_exact():
    *_, problem = _session()
    two = solve_two_step(problem)
    T = problem.T_world_tool_measured[None]
    psi = fixed_point_equations(problem, two.x, T)
    assert psi.shape == (1, 9 + 3 + 6)
    np.testing.assert_allclose(psi, 0.0, atol=1e-10)  # m^2 and m rad scale terms, increments below 1e-12
    # the closed-form noise derivative against central differences of psi in the measurements
    from optcal.solvers.two_step_terms import EstimatingTerms

    sig_p, sig_o = problem.noise.sigma_position_m, problem.noise.sigma_orientation_rad
    X = two.x[None]
    psi_y = EstimatingTerms(problem, X, T).psi_y(sig_p, sig_o)[0]
    rng = np.random.default_rng(0)
    for col in rng.choice(problem.n_data_rows, 12, replace=False):
        i, axis = divmod(int(col), 6)
        h = 1e-4
        out = []
        for sign in (1, -1):
            Tp = T.copy()
            if axis < 3:
                Tp[0, i, axis, 3] += sign * h * sig_p
            else:
                w = np.zeros(3)
                w[axis - 3] = sign * h * sig_o
                Tp[0, i, :3, :3] = Tp[0, i, :3, :3] @ exp_so3(w)
            out.append(fixed_point_equations(problem, X, Tp)[0])
        np.testing.assert_allclose(psi_y[:, col], (out[0] - out[1]) / (2 * h), rtol=1e-6, atol=1e-12)


def test_the_sensitivity_is_how_the_alternation_moves_with_the_measurements():
    """``D dy`` against the two-step re-run on measurements moved by ``eps dy`` (a known answer)."""
    *_, problem = _session()
    ident = analyse_identifiability(problem)
    two = solve_two_step(problem, ident)
    own = np.flatnonzero(np.isfinite(two.std) & (two.std > 0))
    T = problem.T_world_tool_measured
    D = fixed_point_sensitivity(problem, two.x, T[None], own)[0]
    rng = np.random.default_rng(1)
    sig_p, sig_o = problem.noise.sigma_position_m, problem.noise.sigma_orientation_rad
    for _ in range(3):
        dy = rng.normal(size=(problem.n_poses, 6))
        eps = 1e-3
        moved = []
        for sign in (1, -1):
            Tp = T.copy()
            Tp[:, :3, 3] += sign * eps * sig_p * dy[:, :3]
            Tp[:, :3, :3] = Tp[:, :3, :3] @ exp_so3(sign * eps * sig_o * dy[:, 3:])
            moved.append(solve_two_step(problem.replace(T_world_tool_measured=Tp), ident).x[own])
        np.testing.assert_allclose((moved[0] - moved[1]) / (2 * eps), D @ dy.ravel(), rtol=1e-4, atol=1e-9)


def test_the_batch_solver_is_the_alternation_and_the_solver_reports_its_covariance():
    setup, truth, _ = _session()
    x_true = truth_vector(setup, *datum_truth(setup, truth))
    problems = [_session(seed=s)[2] for s in range(4)]
    ident = analyse_identifiability(problems[0])
    own = np.flatnonzero(ident.estimated)
    T = np.stack([p.T_world_tool_measured for p in problems])
    X, ok = solve_fixed_points(problems[0], T, own, x0=x_true)
    C = fixed_point_covariance(problems[0], X, T, own)
    assert ok.all()
    reg = problems[0].parameters
    for k, p in enumerate(problems):
        two = solve_two_step(p, ident)
        assert two.converged and two.std_kind == "two_step_own"
        np.testing.assert_allclose(X[k], two.x, atol=1e-10)  # the same fixed point (m, rad)
        first = two.to_json()["two_step"]["first_order_std"]
        reported = np.array([first[reg[i].name] / reg[i].to_display for i in own])
        np.testing.assert_allclose(np.sqrt(np.diag(C[k]))[own], reported, rtol=1e-5)
        # where first order holds (this design) the valley correction moves it by the difference
        # between the estimate's own std and a nearby truth's (its predicted poses): a few %
        np.testing.assert_allclose(two.std[own], reported, rtol=0.07)


def test_the_two_step_own_stds_are_honest_over_4000_seeds():
    """rms(error / std) per parameter in [0.95, 1.05] (sampling std of an rms over 4000 seeds: 0.011).

    The fast path: every session's fixed point by :func:`solve_fixed_points` (the same
    fixed point as :func:`solve_two_step`, held to 1e-10 by the test above; here to
    1e-9 m / rad, 1e-5 of the smallest std) and its std by
    :func:`fixed_point_covariance` at that session's estimate, as the solver reports it.
    """
    setup, truth, design = _session()
    design = design.replace(T_world_tool_measured=None)
    ident = analyse_identifiability(design)
    own = np.flatnonzero(ident.estimated)
    x_true = truth_vector(setup, *datum_truth(setup, truth))
    S, N = 4000, design.n_poses
    T_true = design.predict(x_true)
    y = np.random.default_rng(19).normal(size=(S, N, 6))
    T = np.tile(T_true, (S, 1, 1, 1))
    T[..., :3, 3] += design.noise.sigma_position_m * y[..., :3]
    T[..., :3, :3] = T[..., :3, :3] @ exp_so3(design.noise.sigma_orientation_rad * y[..., 3:])
    problem = design.replace(T_world_tool_measured=T[0])
    D0 = fixed_point_sensitivity(problem, x_true, T_true[None], own)[0]
    X0 = np.tile(x_true, (S, 1))
    X0[:, own] += y.reshape(S, -1) @ D0.T  # a first-order start: fewer iterations, the same root
    X, ok = solve_fixed_points(problem, T, own, x0=X0, tol=1e-9)
    assert ok.all()
    std = np.concatenate(
        [
            np.sqrt(
                np.einsum("sii->si", fixed_point_covariance(problem, X[i : i + 1000], T[i : i + 1000], own))
            )
            for i in range(0, S, 1000)
        ]
    )[:, own]
    rms = np.sqrt(np.mean(((X - x_true)[:, own] / std) ** 2, axis=0))
    np.testing.assert_allclose(rms, 1.0, atol=0.05)


def test_the_valley_covariance_is_the_first_order_where_first_order_holds():
    """On the random design (first-order stds honest to 1 % over 4000 seeds) the score interval
    is one first-order std on each side and the covariance is the first order's, but for the
    few % between the std at the estimate (its residuals) and at a truth (its predicted poses)."""
    *_, problem = _session()
    two = solve_two_step(problem)
    own = np.flatnonzero(np.isfinite(two.std) & (two.std > 0))
    C = fixed_point_covariance(problem, two.x, problem.T_world_tool_measured[None], own)[0][np.ix_(own, own)]
    valley = valley_covariance(problem, two.x, own, C)
    np.testing.assert_allclose(valley.interval, 1.0, atol=0.08)
    assert not valley.capped
    np.testing.assert_allclose(np.sqrt(np.diag(valley.covariance)), np.sqrt(np.diag(C)), rtol=0.07)
    assert np.linalg.eigvalsh(valley.covariance).min() > -1e-12 * np.abs(C).max()  # a covariance


def test_the_valley_interval_ends_where_a_hypothesised_truth_is_one_own_std_away():
    """A known answer for the construction, recomputed independently on a corner session: at each
    end of the interval, the full alternation run on the model's poses moved along the valley's
    noise direction lands at a fixed point whose own first-order std of q5 (from its own predicted
    poses) equals its distance from the estimate (q5 is the parameter the valley moves most)."""
    setup, _, meas = _corner_session(1)
    problem = build_problem(setup, meas)
    two = solve_two_step(problem)
    assert two.converged
    own = np.flatnonzero(np.isfinite(two.std) & (two.std > 0))
    T = problem.T_world_tool_measured
    C = fixed_point_covariance(problem, two.x, T[None], own)[0][np.ix_(own, own)]
    valley = valley_covariance(problem, two.x, own, C)
    t_minus, t_plus = valley.interval
    assert not valley.capped and max(t_minus, t_plus) > 1.02  # the valley is re-measured here
    s = np.sqrt(np.diag(C))
    lam, V = np.linalg.eigh(C / np.outer(s, s))
    v = V[:, -1] * s * np.sqrt(lam[-1])
    j = int(np.argmax(np.abs(v) / s))
    assert problem.parameters[own[j]].name == "offset.q5"
    T_model = problem.predict(two.x)
    w = np.linalg.lstsq(fixed_point_sensitivity(problem, two.x, T_model[None], own)[0], v, rcond=None)[0]
    ends = []
    for t in (t_plus, -t_minus):
        Tt = problem.noise.perturb(T_model, (t * w).reshape(problem.n_poses, 6))
        end = solve_two_step(problem.replace(T_world_tool_measured=Tt))
        assert end.converged
        C_end = fixed_point_covariance(problem, end.x, problem.predict(end.x)[None], own)[0]
        i = own[j]
        np.testing.assert_allclose(abs(end.x[i] - two.x[i]), np.sqrt(C_end[i, i]), rtol=5e-3)
        ends.append(end.x[own])
    # the chord through both ends carries the valley: q5's std is tau |beta_q5|
    beta = (ends[0] - ends[1]) / (t_plus + t_minus)
    expected = np.sqrt(C[j, j] - v[j] ** 2 + max(t_plus, t_minus) ** 2 * beta[j] ** 2)
    np.testing.assert_allclose(np.sqrt(valley.covariance[j, j]), expected, rtol=1e-3)
    np.testing.assert_allclose(two.std[own[j]], expected, rtol=1e-3)  # what the solver reports
    doc = two.to_json()["two_step"]
    assert doc["valley_corrected"] and doc["valley_interval_over_first_order"]["plus"] == t_plus
    assert "re-measured by a score-type interval" in calibration_summary(two)


def test_a_spurious_fixed_point_of_a_seeded_session_is_reported_not_converged(tmp_path, capsys):
    """Session 3 of the issue's recipe: the alternation stops, "converged", at q5 = -11.65 deg
    (truth -8.40, lm -8.399): a stationary point of its own position objective that is not its
    minimum (chi2 207.38 where least squares from the start finds 200.15)."""
    setup, truth, meas = _corner_session(3)
    two = solve_calibration(setup, meas, method="two-step")
    lm = solve_calibration(setup, meas)
    assert lm.converged and abs(lm.value("offset.q5") - truth.offsets_rad[4]) < 5 * lm.std_of("offset.q5")
    assert not two.converged
    assert "increments below 1e-12" in two.solver.message  # the alternation itself stopped
    assert "spurious fixed point" in two.solver.message and "use method='lm'" in two.solver.message
    assert abs(two.value("offset.q5") - lm.value("offset.q5")) > np.deg2rad(2.0)
    # a fixed point all the same: it keeps its own covariance, named as such, not the joint problem's
    assert two.std_kind == "two_step_own"
    joint = two.to_json()["two_step"]["joint_problem_std"]
    assert np.rad2deg(two.std_of("offset.q5")) > 10 * joint["offset.q5"]
    # through the CLI: exit 1, the reason printed
    data = write_measurements(tmp_path / "m.csv", meas)
    rc = main(
        [
            "calibrate",
            "--setup",
            str(ROOT_EXAMPLES / "setup.toml"),
            "--data",
            str(data),
            "--out",
            str(tmp_path / "cal"),
            "--method",
            "two-step",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 1 and "NOT CONVERGED" in out and "spurious fixed point" in out and "--method lm" in out
    doc = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert doc["converged"] is False and doc["std_kind"] == "two_step_own"
    assert doc["two_step"]["spurious_fixed_point"] is True


def test_normal_sessions_of_the_same_recipe_are_not_called_spurious():
    for seed in (0, 1, 2, 4):
        setup, _, meas = _corner_session(seed)
        two = solve_calibration(setup, meas, method="two-step")
        assert two.converged, (seed, two.solver.message)


def test_a_non_converged_two_step_reports_no_stds_never_the_joint_problems():
    *_, problem = _session()
    two = solve_two_step(problem, max_iterations=3)
    assert not two.converged and two.std_kind == "none"
    assert "method='lm'" in two.solver.message
    assert np.all(np.isnan(two.std)) and np.all(np.isnan(two.covariance))
    doc = two.to_json()
    assert doc["std_kind"] == "none" and "joint_problem_std" not in doc["two_step"]
    assert all(p["std"] is None for p in doc["parameters"].values())
    assert all(o["std_deg"] is None for o in doc["offsets"].values())
    assert "kind none" in calibration_summary(two)


@pytest.mark.parametrize(
    "kwargs, kind",
    [
        ({}, "cramer_rao"),
        ({"std_from": "residuals"}, "residual_scaled"),
        ({"loss": "huber"}, "robust"),
        ({"method": "two-step"}, "two_step_own"),
    ],
)
def test_every_result_names_its_std_kind_in_json_summary_and_report(kwargs, kind):
    setup = leg_setup()
    meas = simulate_measurements(setup, random_poses(setup, 32, seed=5), truth_away(setup), seed=1)
    result = solve_calibration(setup, meas, **kwargs)
    assert result.converged and result.std_kind == kind and kind in STD_KINDS
    assert result.to_json()["std_kind"] == kind
    assert f"kind {kind}: {STD_KINDS[kind]}" in calibration_summary(result)
    if kind == "two_step_own":  # the report's line (rendering figures takes seconds: once)
        html = render_calibration_report(result).html
        assert f"<th>std kind</th><td>{kind}: " in html
        assert "<th>two-step stds</th><td>first order" in html  # how they were made
        assert "two-step stds: first order" in calibration_summary(result)


def test_lm_is_untouched_by_the_two_step_checks():
    *_, problem = _session()
    lm = solve_lm(problem)
    assert lm.converged and lm.std_kind == "cramer_rao" and "two_step" not in lm.to_json()


def test_the_result_says_where_first_order_stds_are_not_enough():
    """On the corner recipe q5, tool.x and tool.ry lie along a nearly flat valley of the two-step's
    objective: its stds change by 30 % within one std there (rms z 1.10-1.16 over 2000 seeds,
    benchmarks/two_step_honesty.py), against 4 % on the random design whose stds are honest."""
    *_, problem = _session()
    doc = solve_two_step(problem).to_json()["two_step"]
    assert doc["first_order_std_reliable"] and doc["first_order_std_change_per_sigma"] < 0.1
    setup, _, meas = _corner_session(0)
    doc = solve_calibration(setup, meas, method="two-step").to_json()["two_step"]
    assert not doc["first_order_std_reliable"] and doc["first_order_std_change_per_sigma"] > 0.2


def test_an_offset_only_a_prior_resolves_is_an_echo_for_the_two_step():
    """The two-step ignores priors: with a base prior (which resolves q1 for lm), its q1 still only
    echoes the start, so it gets no std (it had a meaningless ±0.002 deg)."""
    from optcal.files.setup_file import setup_from_tables
    from tests.helpers import leg_raw

    raw = leg_raw()
    raw["base"] = dict(raw["base"], prior_std_xyz_mm=[1.0] * 3, prior_std_rot_deg=[0.1] * 3)
    setup = setup_from_tables(raw)
    meas = simulate_measurements(setup, random_poses(setup, 48, seed=2), truth_away(setup, 1.0, 0.1), seed=4)
    lm = solve_calibration(setup, meas)
    two = solve_calibration(setup, meas, method="two-step")
    assert lm.identifiability.determined_by[0] == "prior" and np.isfinite(lm.std_of("offset.q1"))
    assert two.converged and two.to_json()["offsets"]["q1"]["determined_by"] == "initial guess"
    assert np.isnan(two.std_of("offset.q1")) and two.to_json()["offsets"]["q1"]["std_deg"] is None
    assert np.sum(np.isfinite(two.std) & (two.std > 0)) == 16
