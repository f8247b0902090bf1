"""Each evaluation once, the same numbers (issue 28): the fused residual and Jacobian pass, the solve's
kept evaluations reused by its finish, the stacked solve's pose errors, the direct QR."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import optcal.identification.stacked_qr as stacked_qr
from optcal.errors import ArgumentError
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.problem_from_setup import build_problem
from optcal.identification.stacked_qr import r_factor
from optcal.solvers.covariance import finish_result
from optcal.solvers.evaluations import Evaluations
from optcal.solvers.lm import solve_lm
from optcal.solvers.lm_stacked import solve_stacked
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import leg_setup, random_poses, truth_away

MARKERS_M = np.array([[0.05, 0.0, 0.02], [-0.03, 0.06, 0.0], [0.0, -0.04, 0.07]])


def _problem(kind: str, n: int = 40) -> IdentificationProblem:
    setup = leg_setup(model={"geometry": "lengths"}) if kind == "markers" else leg_setup()
    poses, truth = random_poses(setup, n, seed=3), truth_away(setup, mm=5.0, deg=1.0, seed=3)
    if kind == "sessions":
        poses = dataclasses.replace(poses, extra={"session": ["a"] * (n // 2) + ["b"] * (n - n // 2)})
    kw = {"marker_xyz_m": MARKERS_M} if kind == "markers" else {}
    meas = simulate_measurements(setup, poses, truth, seed=3, orientation=kind != "position only", **kw)
    if kind == "markers":  # some markers missing
        p = meas.p_markers_m.copy()
        p[::7, 1] = np.nan
        meas = dataclasses.replace(meas, p_markers_m=p)
    problem = build_problem(setup, meas)
    return problem.replace(T_world_tool_measured=None) if kind == "plan" else problem


KINDS = ("full pose", "position only", "markers", "sessions", "plan")


@pytest.mark.parametrize("kind", KINDS)
def test_errors_and_jacobians_are_pose_errors_and_pose_jacobians_bit_for_bit(kind):
    problem = _problem(kind)
    x = np.random.default_rng(1).normal(0.0, 1e-3, problem.n_parameters)
    (e_pos, e_ori), J = problem.errors_and_jacobians(x)
    ref_pos, ref_ori = problem.pose_errors(x)
    np.testing.assert_array_equal(e_pos, ref_pos, strict=True)
    np.testing.assert_array_equal(e_ori, ref_ori, strict=True)
    np.testing.assert_array_equal(J, problem.pose_jacobians(x), strict=True)
    np.testing.assert_array_equal(problem.weighted_errors((e_pos, e_ori)), problem.data_residual(x), strict=True)
    assert kind == "plan" or np.abs(e_pos).max() > 1e-4  # errors that are not zero compared


def _counted(monkeypatch):
    """Every point at which pose_errors and the Jacobian are evaluated, as bytes."""
    seen: dict[str, list[bytes]] = {"errors": [], "jacobian": []}
    errors, jacobian = IdentificationProblem.pose_errors, IdentificationProblem.jacobian

    def count_errors(self, x):
        seen["errors"].append(np.asarray(x, float).tobytes())
        return errors(self, x)

    def count_jacobian(self, x):
        seen["jacobian"].append(np.asarray(x, float).tobytes())
        return jacobian(self, x)

    monkeypatch.setattr(IdentificationProblem, "pose_errors", count_errors)
    monkeypatch.setattr(IdentificationProblem, "jacobian", count_jacobian)
    return seen


def _assert_same_result(a, b):
    for name in ("x", "std", "covariance"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), strict=True)
    for stats in ("before", "after"):
        np.testing.assert_array_equal(getattr(a, stats).position_mm, getattr(b, stats).position_mm, strict=True)
        np.testing.assert_array_equal(getattr(a, stats).orientation_deg, getattr(b, stats).orientation_deg, strict=True)
    np.testing.assert_array_equal(a.outliers.statistic, b.outliers.statistic, strict=True)
    assert (a.chi2_per_dof, a.noise_position_mm, a.noise_orientation_deg) == (
        b.chi2_per_dof, b.noise_position_mm, b.noise_orientation_deg
    )
    assert a.solver == b.solver


@pytest.mark.parametrize("loss", ["linear", "huber"])
def test_a_solve_evaluates_no_point_twice_and_finishes_as_a_fresh_finish_does(loss, monkeypatch):
    problem = _problem("full pose")
    ident = analyse_identifiability(problem)
    x0 = np.zeros(problem.n_parameters)
    seen = _counted(monkeypatch)
    result = solve_lm(problem, ident, x0=x0, loss=loss)
    assert result.converged
    # each point's errors and Jacobian computed once, the start's and the solution's included
    assert len(seen["errors"]) == len(set(seen["errors"])) >= 3
    assert len(seen["jacobian"]) == len(set(seen["jacobian"])) >= 2
    assert result.x.tobytes() in seen["errors"] and x0.tobytes() in seen["errors"]
    s = result.solver
    fresh = finish_result(
        problem, ident, result.x, x0, "lm", s.status, s.message, s.n_evaluations, s.n_jacobians,
        iterations=s.iterations, loss=loss,
    )
    _assert_same_result(result, fresh)


def test_the_stacked_solve_hands_its_pose_errors_at_the_solution_to_the_finish(monkeypatch):
    problem = _problem("sessions", n=300)
    ident = analyse_identifiability(problem)
    monkeypatch.setattr(stacked_qr, "CHUNK_POSES", 64)  # several chunks
    est = np.flatnonzero(ident.estimated)
    big = solve_stacked(problem, problem.zero(), est)
    for mine, ref in zip(big.errors, problem.pose_errors(big.x), strict=True):
        np.testing.assert_array_equal(mine, ref, strict=True)
    seen = _counted(monkeypatch)
    result = solve_lm(problem, ident, stacked=True)
    assert big.x.tobytes() not in seen["errors"] and result.x.tobytes() not in seen["errors"]
    np.testing.assert_array_equal(result.x, big.x, strict=True)
    s = result.solver
    fresh = finish_result(
        problem, ident, result.x, problem.zero(), "lm", s.status, s.message, s.n_evaluations, s.n_jacobians,
        iterations=s.iterations, stacked=True, r_factor=big.R,
    )
    _assert_same_result(result, fresh)


@pytest.mark.parametrize("stacked", [False, True])
def test_the_solve_takes_what_the_analysis_evaluated_at_its_start_and_gets_the_same_result(stacked, monkeypatch):
    problem = _problem("sessions", n=300) if stacked else _problem("full pose")
    if stacked:  # the stacked path at a small size, several chunks
        monkeypatch.setattr(stacked_qr, "CHUNK_POSES", 64)
        monkeypatch.setattr(stacked_qr, "DENSE_MAX_ROWS", 600)
    x0 = problem.zero()
    plain_ident = analyse_identifiability(problem)
    plain = solve_lm(problem, plain_ident, x0=x0)
    counted = _counted(monkeypatch)
    seen: dict = {}
    ident = analyse_identifiability(problem, seen=seen)
    assert sorted(seen) == (["errors"] if stacked else ["data_jacobian", "errors"])
    result = solve_lm(problem, ident, x0=x0, evaluations=Evaluations.seen_at(problem, x0, seen))
    # neither the start's errors nor its Jacobian computed again: the analysis's pass gave them
    assert x0.tobytes() not in counted["errors"] and x0.tobytes() not in counted["jacobian"]
    assert counted["errors"] or stacked  # the counter sees the solve's other points
    for mine, ref in zip(seen["errors"], problem.pose_errors(x0), strict=True):
        np.testing.assert_array_equal(mine, ref, strict=True)
    assert (ident.rank, ident.determined_by) == (plain_ident.rank, plain_ident.determined_by)
    np.testing.assert_array_equal(ident.estimated, plain_ident.estimated, strict=True)
    _assert_same_result(result, plain)


@pytest.mark.parametrize("budget", [None, 0])
def test_the_stacked_solve_keeps_its_last_jacobians_for_the_outlier_test_within_the_budget(budget, monkeypatch):
    import optcal.solvers.lm_stacked as lm_stacked

    problem = _problem("full pose", n=300)
    ident = analyse_identifiability(problem)
    monkeypatch.setattr(stacked_qr, "CHUNK_POSES", 64)  # several chunks
    if budget is not None:
        monkeypatch.setattr(lm_stacked, "KEEP_JACOBIANS_BYTES", budget)
    est = np.flatnonzero(ident.estimated)
    big = solve_stacked(problem, problem.zero(), est)
    assert (big.jacobians is None) == (budget == 0)
    if big.jacobians is not None:  # the last pass's, at the solution: data_jacobian's numbers
        np.testing.assert_array_equal(np.concatenate(big.jacobians), problem.data_jacobian(big.x)[:, est], strict=True)
    at: list[bytes] = []
    data_jacobian = IdentificationProblem.data_jacobian

    def counted(self, x):
        at.append(np.asarray(x, float).tobytes())
        return data_jacobian(self, x)

    monkeypatch.setattr(IdentificationProblem, "data_jacobian", counted)
    result = solve_lm(problem, ident, stacked=True)
    # the finish's outlier test computes the Jacobian at the solution only where none was kept
    assert at.count(result.x.tobytes()) == (5 if budget == 0 else 0)
    s = result.solver
    fresh = finish_result(
        problem, ident, result.x, problem.zero(), "lm", s.status, s.message, s.n_evaluations, s.n_jacobians,
        iterations=s.iterations, stacked=True, r_factor=big.R,
    )
    _assert_same_result(result, fresh)


def test_evaluations_keep_the_start_and_the_latest_points():
    problem = _problem("full pose")
    ev = Evaluations(problem, keep=2)
    xs = [np.full(problem.n_parameters, 1e-4 * k) for k in range(5)]
    first = [ev.residual(x) for x in xs]
    # kept (the same array handed back): the start and the latest two; the others computed again
    # (the kept ones asked first: a point computed again is kept in place of the oldest)
    kept = {k: ev.residual(xs[k]) is first[k] for k in (4, 3, 0, 1, 2)}
    assert kept == {4: True, 3: True, 0: True, 1: False, 2: False}
    for x, r in zip(xs, first, strict=True):
        np.testing.assert_array_equal(r, problem.residual(x), strict=True)
    est = np.arange(3, problem.n_parameters)
    J = ev.jacobian(xs[1], est)
    assert ev.jacobian(xs[1], est) is J and ev.jacobian(xs[1], est[1:]) is not J
    np.testing.assert_array_equal(J, problem.jacobian(xs[1])[:, est], strict=True)


@pytest.mark.parametrize("shape", [(15000, 17), (5000, 17), (300, 54), (7, 6), (4, 6)])  # LAPACK beyond 2e5 entries, numpy below
def test_r_factor_is_numpys_r_bit_for_bit_and_leaves_its_input(shape):
    rng = np.random.default_rng(0)
    A = rng.normal(size=shape) * rng.uniform(1e-3, 1e3, size=shape[1])
    before = A.copy()
    R = r_factor(A)
    expected = A if shape[0] <= shape[1] else np.linalg.qr(A, mode="r")
    np.testing.assert_array_equal(R, expected, strict=True)
    np.testing.assert_array_equal(A, before)
    assert R.flags.c_contiguous
    F = np.asfortranarray(A)
    np.testing.assert_array_equal(r_factor(F, overwrite=True), expected, strict=True)


def test_a_finish_refuses_the_evaluations_of_another_problem():
    problem = _problem("full pose")
    ident = analyse_identifiability(problem)
    other = problem.replace(noise=dataclasses.replace(problem.noise, sigma_position_m=1e-3))
    x0 = problem.zero()
    with pytest.raises(ArgumentError, match="evaluations"):
        finish_result(problem, ident, x0, x0, "lm", 1, "", 1, 1, evaluations=Evaluations(other))
