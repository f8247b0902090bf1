"""Several markers on the tool body: Jacobian, recovery, honest stds, identifiability, the reader."""

import numpy as np
import pytest

from optcal.errors import DataError
from optcal.files.measurement_file import measurements_text, parse_poses
from optcal.files.measurement_format import parse_measurement_format
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.parameters import default_registry
from optcal.identification.problem_from_setup import build_problem
from optcal.solvers import solve_lm
from optcal.solvers.calibration import solve_calibration
from optcal.synthetic.simulation import simulate_measurements
from tests.helpers import _fd_jacobian, assert_standard_normal, leg_setup, random_poses, truth_away

MARKERS_M = np.array([[0.05, 0.0, 0.02], [-0.03, 0.06, 0.0], [0.0, -0.04, 0.07]])  # non-collinear


def _drop(meas, rng, fraction=0.15):
    """Marker measurements missing at random (never all of a pose's)."""
    p = meas.p_markers_m.copy()
    drop = rng.random(p.shape[:2]) < fraction
    drop[drop.all(axis=1), 0] = False
    p[drop] = np.nan
    return type(meas)(**{**meas.__dict__, "p_markers_m": p})


@pytest.mark.parametrize("orientation", [True, False])
def test_marker_jacobian_matches_finite_differences_with_missing_markers(orientation):
    setup = leg_setup(model={"geometry": "lengths"})
    meas = simulate_measurements(
        setup,
        random_poses(setup, 10, seed=1),
        truth_away(setup),
        orientation=orientation,
        marker_xyz_m=MARKERS_M,
    )
    meas = _drop(meas, np.random.default_rng(0))
    problem = build_problem(setup, meas)
    assert problem.n_markers == 3 and problem.rows_per_pose == 9 + 3 * orientation
    assert problem.n_observed_rows < problem.n_data_rows
    x = np.random.default_rng(2).normal(0, 0.05, problem.n_parameters)
    J = problem.jacobian(x)
    J_fd = _fd_jacobian(problem, x)
    scale = np.abs(J).max(axis=0)
    np.testing.assert_allclose(J / scale, J_fd / scale, atol=2e-7)
    # a missing marker contributes zero rows
    seen = problem.marker_seen
    rows = problem.pose_jacobians(x)[:, : 3 * 3].reshape(10, 3, 3, -1)
    assert np.all(rows[~seen] == 0.0) and np.all(np.abs(rows[seen]).sum(axis=(1, 2)) > 0)


@pytest.mark.parametrize("orientation", [True, False])
def test_noise_free_recovery_with_three_markers_predicts_new_poses_exactly(orientation):
    setup = leg_setup(noise={"position_mm": 1e-9, "orientation_deg": 1e-9})
    truth = truth_away(setup)
    meas = simulate_measurements(
        setup, random_poses(setup, 40, seed=3), truth, orientation=orientation, marker_xyz_m=MARKERS_M
    )
    meas = _drop(meas, np.random.default_rng(1))
    result = solve_calibration(setup, meas)
    assert result.converged
    np.testing.assert_allclose(result.after.position_mm, 0.0, atol=1e-6)
    # the tool frame's origin is the convention the markers absorb
    det = dict(zip(result.names, result.identifiability.determined_by, strict=True))
    assert {det[f"tool.{c}"] for c in "xyz"} == {"convention"}
    assert {det[f"marker.{k}.{c}"] for k in "123" for c in "xyz"} == {"data"}
    assert {det[f"tool.r{c}"] for c in "xyz"} == ({"data"} if orientation else {"convention"})
    new = random_poses(setup, 20, seed=9)
    true_new = simulate_measurements(setup, new, truth, marker_xyz_m=MARKERS_M)
    model_new = result.problem.replace(
        q_rad=new.q_rad, T_world_tool_measured=None, p_markers_measured=None, pose_labels=None
    )
    np.testing.assert_allclose(model_new.predict_markers(result.x), true_new.p_markers_m, atol=1e-9)
    # the markers' relative geometry comes back exactly, whatever the tool convention
    m = result.problem.marker_xyz(result.x)
    np.testing.assert_allclose(
        np.linalg.norm(m[:, None] - m[None], axis=2),
        np.linalg.norm(MARKERS_M[:, None] - MARKERS_M[None], axis=2),
        atol=1e-9,
    )
    assert set(result.to_json()["markers"]) == {"1", "2", "3"}


def test_errors_over_std_with_markers_are_standard_normal():
    setup = leg_setup(noise={"position_mm": 0.2, "orientation_deg": 0.02})
    quiet = leg_setup(noise={"position_mm": 1e-9, "orientation_deg": 1e-9})
    truth = truth_away(setup, mm=5.0, deg=1.0)
    poses = random_poses(setup, 30, seed=4)
    reference = solve_calibration(
        quiet, simulate_measurements(quiet, poses, truth, orientation=False, marker_xyz_m=MARKERS_M)
    )
    x_true = reference.x
    base = reference.problem.replace(noise=setup.noise)  # same nominal markers for every seed
    ident = analyse_identifiability(base)
    est = ident.estimated
    z = []
    for seed in range(300):
        meas = simulate_measurements(
            setup, poses, truth, seed=seed, orientation=False, marker_xyz_m=MARKERS_M
        )
        result = solve_lm(  # from the truth: the same estimate, fewer evaluations
            base.replace(p_markers_measured=meas.p_markers_m, T_world_tool_measured=meas.T_world_tool), ident,
            x0=x_true,
        )
        assert result.converged
        z.append((result.x[est] - x_true[est]) / result.std[est])
    assert_standard_normal(np.array(z))


def _known_marker_problem(markers_m):
    """Position-only data of markers whose positions on the tool are known (fixed)."""
    setup = leg_setup()
    labels = tuple(str(k + 1) for k in range(len(markers_m)))
    reg = default_registry(setup.chain.joint_names, markers=labels)
    reg = reg.with_priors({f"marker.{k}.{c}": 0.0 for k in labels for c in "xyz"})
    poses = random_poses(setup, 40, seed=6)
    problem = build_problem(setup, poses).replace(
        parameters=reg, use_orientation=False, marker_labels=labels, marker_xyz0=np.asarray(markers_m)
    )
    return problem, analyse_identifiability(problem)


def _tool_rank(problem):
    """Rank of the position-only data Jacobian in the base, tool and offset columns (markers known)."""
    from optcal.identification.identifiability import numerical_rank

    cols = [i for i, p in enumerate(problem.parameters) if p.group != "marker"]
    return numerical_rank(problem.data_jacobian(problem.zero())[:, cols])[0]


def test_three_non_collinear_markers_make_the_tool_orientation_identifiable_from_positions():
    tool_rot = [f"tool.r{c}" for c in "xyz"]
    problem, ident = _known_marker_problem(MARKERS_M)
    det = dict(zip(ident.names, ident.determined_by, strict=True))
    # the known marker positions (the adapter's drawing) are what determines it: a "prior"
    assert [det[n] for n in tool_rot] == ["prior"] * 3
    result = solve_lm(problem.replace(T_world_tool_measured=problem.predict(problem.zero())), ident)
    assert np.all(np.isfinite(result.std[[problem.parameters.index(n) for n in tool_rot]]))
    # the leg's datum: 18 parameters, q1 into the base, q6 into the tool -> 16 (13 from one point)
    assert _tool_rank(problem) == 16
    # one known marker: its position is all a pose shows, as from one point (rank 13)
    one, ident_one = _known_marker_problem(MARKERS_M[:1])
    assert _tool_rank(one) == 13
    assert "convention" in {ident_one.determined_by[ident_one.names.index(n)] for n in tool_rot} | {
        ident_one.determined_by[ident_one.names.index("offset.q6")]
    }
    # three collinear markers leave the rotation about their line free
    line = np.outer([1.0, 2.0, -1.5], [0.03, 0.01, 0.02])
    collinear, _ = _known_marker_problem(line)
    assert _tool_rank(collinear) == 15


def _marker_file(setup, drop=None):
    meas = simulate_measurements(
        setup, random_poses(setup, 6, seed=2), truth_away(setup), marker_xyz_m=MARKERS_M
    )
    if drop is not None:
        meas.p_markers_m[drop] = np.nan
    return meas, measurements_text(meas, parse_measurement_format({}))


def test_an_empty_marker_drops_that_marker_only():
    setup = leg_setup()
    meas, text = _marker_file(setup, drop=(2, 1))
    assert ",,," in text.splitlines()[3]
    back = parse_poses(text, setup.chain.joint_names, True)
    assert back.marker_labels == ("1", "2", "3")
    assert np.isnan(back.p_markers_m[2, 1]).all() and np.isfinite(back.p_markers_m[2, [0, 2]]).all()
    np.testing.assert_allclose(
        back.p_markers_m[np.isfinite(back.p_markers_m)],
        meas.p_markers_m[np.isfinite(meas.p_markers_m)],
        atol=1e-15,
    )
    chosen = parse_poses(
        text, setup.chain.joint_names, True, fmt=parse_measurement_format({"markers": [1, 3]})
    )
    assert chosen.marker_labels == ("1", "3")
    single = parse_poses(text, setup.chain.joint_names, True, fmt=parse_measurement_format({"markers": [3]}))
    assert single.p_markers_m is None
    np.testing.assert_allclose(single.T_world_tool[:, :3, 3], meas.p_markers_m[:, 2], atol=1e-15)


def test_identical_marker_columns_are_reported_with_the_fix():
    setup = leg_setup()
    meas, _ = _marker_file(setup)
    meas.p_markers_m[:, 2] = meas.p_markers_m[:, 1]
    text = measurements_text(meas, parse_measurement_format({}))
    with pytest.raises(DataError, match=r"markers 2 and 3 have identical columns .* markers = \[1, 2\]"):
        parse_poses(text, setup.chain.joint_names, True)
    with pytest.raises(DataError, match="markers names marker 5"):
        parse_poses(text, setup.chain.joint_names, True, fmt=parse_measurement_format({"markers": [1, 5]}))
