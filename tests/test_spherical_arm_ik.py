"""Closed-form IK of spherical-shoulder, spherical-wrist arms: exact, complete, data-driven."""

import dataclasses

import numpy as np
import pytest

from optcal.errors import ModelError
from optcal.kinematics.chain import load_registered_chain
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import exp_so3, log_so3
from optcal.planners.reachability.elbow_sweep import reachability
from optcal.planners.reachability.measurer import measurer_reachability
from optcal.planners.reachability.numeric_ik import numeric_reachability
from optcal.planners.reachability.reachability import REASONS
from optcal.planners.reachability.spherical_arm_ik import SphericalArm
from optcal.planners.reachability.spherical_group import SphericalGroup

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def iiwa():
    return load_registered_chain("iiwa14")


@pytest.fixture(scope="module")
def arm(iiwa):
    return SphericalArm.from_chain(iiwa)


def wrap(x):
    return (np.asarray(x) + np.pi) % (2 * np.pi) - np.pi


def margin_of(q, lo, hi):
    """Least distance (N,) [rad] of configurations (N, 7) to the limits, angles taken modulo 2 pi."""
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    return np.min(half - np.abs(wrap(q - mid)), axis=1)


def pose_errors(chain, q, T):
    F = fk(chain, q)
    dp = np.linalg.norm(F[:, :3, 3] - T[:, :3, 3], axis=1)
    dR = np.linalg.norm(log_so3(np.swapaxes(T[:, :3, :3], 1, 2) @ F[:, :3, :3]), axis=1)
    return dp, dR


def assert_solutions_exact(chain, T, q, tol=1e-9):
    """Every non-NaN solution q (N, M, B, 7) reproduces its target T (N, 4, 4)."""
    found = ~np.isnan(q).any(axis=-1)
    targets = np.broadcast_to(T[:, None, None], (*q.shape[:3], 4, 4))[found]
    dp, dR = pose_errors(chain, q[found], targets)
    np.testing.assert_array_less(dp, tol)
    np.testing.assert_array_less(dR, tol)
    return found


def rigid(rng, scale_m=0.1):
    T = np.eye(4)
    T[:3, :3] = exp_so3(rng.normal(size=3))
    T[:3, 3] = rng.normal(size=3) * scale_m
    return T


def reframed(chain, rng, tilt=0.0):
    """The same class of arm written differently: other base, joint frames, axis signs, lengths.

    ``tilt`` > 0 also tilts axes 2, 4 and 6 (through the points where they meet the others),
    so that neither spherical group is orthogonal any more.
    """
    n = chain.n_joints
    placements, axes = chain.placements.copy(), chain.axes.copy()
    placements[:, :3, 3] *= rng.uniform(0.8, 1.25, (n, 1))
    for k in (1, 3, 5):
        axes[k] = axes[k] + tilt * rng.normal(size=3)
        axes[k] /= np.linalg.norm(axes[k])
    axes *= rng.choice([-1.0, 1.0], n)[:, None]
    frames = [rigid(rng, 0.0) for _ in range(n)]
    prev, new = rigid(rng), []
    for k in range(n):
        new.append(np.linalg.inv(prev) @ placements[k] @ frames[k])
        axes[k] = frames[k][:3, :3].T @ axes[k]
        prev = frames[k]
    return dataclasses.replace(
        chain,
        name="reframed",
        placements=np.stack(new),
        axes=axes,
        T_last_tip=np.linalg.inv(frames[-1]) @ chain.T_last_tip,
    )


def branch_of(arm, q):
    """Index (N,) of the branch that reproduces q at its own elbow angle, and the mismatch [rad]."""
    T, psi = fk(arm.chain, q), arm.arm_angle(q)
    sols = np.stack([arm.solve(T[i : i + 1], psi[i : i + 1])[0, 0] for i in range(len(q))])
    gap = np.abs(wrap(sols - q[:, None])).max(axis=-1)
    b = np.nanargmin(gap, axis=1)
    return b, gap[np.arange(len(q)), b]


def grid_loss(arm, q, n_psi):
    """Most any joint moves (N,) [rad] from q to its own branch at the nearest grid elbow angles.

    The margin is 1-Lipschitz in the joint angles (max norm), so a sweep over
    that grid finds at least ``margin(q) - grid_loss``.
    """
    grid = np.linspace(-np.pi, np.pi, n_psi, endpoint=False)
    b, _ = branch_of(arm, q)
    T, psi = fk(arm.chain, q), arm.arm_angle(q)
    k = np.floor((psi + np.pi) / (2 * np.pi / n_psi)).astype(int)
    loss = np.empty(len(q))
    for i in range(len(q)):
        near = grid[[k[i] % n_psi, (k[i] + 1) % n_psi]]
        sols = arm.solve(T[i : i + 1], near)[0, :, b[i]]
        loss[i] = np.abs(wrap(sols - q[i])).max(axis=-1).min()
    return loss


# -- solve ------------------------------------------------------------------------------------


def test_solve_reproduces_every_target_on_every_branch(iiwa, arm):
    rng = np.random.default_rng(0)
    q0 = rng.uniform(iiwa.lower_rad, iiwa.upper_rad, (60, 7))
    T = fk(iiwa, q0)
    q = arm.solve(T, np.linspace(-np.pi, np.pi, 12, endpoint=False))
    assert q.shape == (60, 12, 8, 7)
    found = assert_solutions_exact(iiwa, T, q)
    assert found.all()  # an orthogonal shoulder and wrist make every rotation: 8 solutions at every psi
    # the 8 branches are distinct solutions
    gaps = np.abs(wrap(q[:, :, :, None] - q[:, :, None, :])).max(axis=-1)
    assert np.all(gaps[:, :, ~np.eye(8, dtype=bool)] > 1e-6)


def test_solve_recovers_the_configuration_at_its_elbow_angle(iiwa, arm):
    rng = np.random.default_rng(1)
    q0 = rng.uniform(iiwa.lower_rad, iiwa.upper_rad, (40, 7))
    _, gap = branch_of(arm, q0)
    np.testing.assert_array_less(gap, 1e-9)


@pytest.mark.parametrize(
    "q_deg",
    [
        [0, 0, 0, 0, 0, 0, 0],  # straight up: shoulder and wrist locked, elbow at full stretch
        [20, 0, 10, 60, 30, 0, 5],  # a2 = a6 = 0: both groups locked
        [20, 30, 10, 60, 30, 0, 5],  # a6 = 0
        [-40, 70, -100, -90, 120, -80, 170],
    ],
)
def test_singular_targets_are_solved_exactly(iiwa, arm, q_deg):
    T = fk(iiwa, np.deg2rad([q_deg]))
    q = arm.solve(T, np.linspace(-np.pi, np.pi, 36, endpoint=False))
    assert assert_solutions_exact(iiwa, T, q).any()
    r = reachability(arm, T, iiwa.lower_rad, iiwa.upper_rad)
    assert r.ok[0]
    dp, dR = pose_errors(iiwa, r.q_rad, T)
    assert dp[0] < 1e-9 and dR[0] < 1e-9


@pytest.mark.parametrize("tilt", [0.0, 0.4])
def test_any_arm_of_the_class_is_read_from_its_chain(iiwa, tilt):
    """Other base, frames, signs and lengths (and, tilted, non-orthogonal groups): same guarantees."""
    rng = np.random.default_rng(5)
    chain = reframed(iiwa, rng, tilt)
    arm = SphericalArm.from_chain(chain)
    q0 = rng.uniform(-np.pi, np.pi, (40, 7))
    T = fk(chain, q0)
    found = assert_solutions_exact(chain, T, arm.solve(T, np.linspace(-np.pi, np.pi, 12, endpoint=False)))
    # orthogonal groups make every rotation; tilted ones not all (NaN there), yet every pose is solved
    assert found.all() if tilt == 0.0 else found.any(axis=(1, 2)).all()
    _, gap = branch_of(arm, q0)
    np.testing.assert_array_less(gap, 1e-9)


def test_euler_shortcut_matches_the_general_split(iiwa, arm):
    general = dataclasses.replace(
        arm,
        _shoulder=SphericalGroup.build(*arm._axes[:3], allow_euler=False),
        _wrist=SphericalGroup.build(*arm._axes[4:], allow_euler=False),
    )
    assert arm._shoulder.euler and not general._shoulder.euler
    rng = np.random.default_rng(2)
    T = fk(iiwa, rng.uniform(iiwa.lower_rad, iiwa.upper_rad, (30, 7)))
    psi = np.linspace(-np.pi, np.pi, 10, endpoint=False)
    np.testing.assert_allclose(wrap(arm.solve(T, psi) - general.solve(T, psi)), 0.0, atol=1e-9)
    lo, hi = iiwa.lower_rad, iiwa.upper_rad
    a, b = reachability(arm, T, lo, hi), reachability(general, T, lo, hi)
    np.testing.assert_allclose(a.margin_rad, b.margin_rad, atol=1e-9)


# -- reachability -----------------------------------------------------------------------------


def test_configurations_inside_the_limits_are_reachable_with_their_margin(iiwa, arm):
    rng = np.random.default_rng(3)
    lo, hi = iiwa.lower_rad, iiwa.upper_rad
    q0 = rng.uniform(lo + 10 * DEG, hi - 10 * DEG, (150, 7))
    T = fk(iiwa, q0)
    n_psi = 72
    r = reachability(arm, T, lo, hi, n_psi=n_psi)
    assert r.ok.all() and np.all(r.reason == 0)
    dp, dR = pose_errors(iiwa, r.q_rad, T)
    np.testing.assert_array_less(dp, 1e-9)
    np.testing.assert_array_less(dR, 1e-9)
    assert np.all((r.q_rad >= lo) & (r.q_rad <= hi))
    np.testing.assert_allclose(r.margin_rad, margin_of(r.q_rad, lo, hi), atol=1e-12)
    # the sweep finds at least the original's margin less what moving to the nearest grid psi costs
    loss = grid_loss(arm, q0, n_psi)
    np.testing.assert_array_less(margin_of(q0, lo, hi) - loss - 1e-9, r.margin_rad)
    assert np.median(loss) < 2 * DEG  # the bound is not vacuous: 5 deg grid, about 2.5 deg of psi away
    # and usually more: the elbow angle is free
    assert np.mean(r.margin_rad > margin_of(q0, lo, hi) + 1e-9) > 0.5


def test_targets_beyond_reach_give_reason_1(iiwa, arm):
    T = np.tile(np.eye(4), (3, 1, 1))
    T[0, :3, 3] = [2.0, 0.0, 0.3]  # 2 m away
    T[1, :3, 3] = [0.0, -1.2, 1.5]
    # wrist point on the shoulder: closer than the elbow can fold
    T[2, :3, 3] = arm.shoulder_m - T[2, :3, :3] @ arm.wrist_in_flange_m
    r = reachability(arm, T, iiwa.lower_rad, iiwa.upper_rad)
    np.testing.assert_array_equal(r.reason, [1, 1, 1])
    assert not r.ok.any() and np.isnan(r.q_rad).all() and np.all(r.margin_rad == -np.inf)
    assert r.reason_words == ("out of reach",) * 3
    assert np.isnan(arm.solve(T, [0.0, 1.0])).all()


def test_a_target_only_reachable_beyond_a_limit_gives_reason_2(iiwa, arm):
    """|SW| fixes |a4| (both elbow signs): 125 deg needs a4 beyond its 120 deg limit."""
    rng = np.random.default_rng(4)
    q0 = rng.uniform(iiwa.lower_rad + 0.2, iiwa.upper_rad - 0.2, (2, 7))
    q0[:, 3] = np.deg2rad([125.0, 115.0])
    T = fk(iiwa, q0)
    lo, hi = iiwa.lower_rad, iiwa.upper_rad
    r = reachability(arm, T, lo, hi)
    np.testing.assert_array_equal(r.reason, [2, 0])
    assert REASONS[2] == "joint limits"
    np.testing.assert_allclose(abs(r.q_rad[1, 3]), 115 * DEG, atol=1e-9)
    # 5 deg from the elbow limit: fine with margin 4 deg, not with 6 deg
    assert reachability(arm, T[1:], lo, hi, margin_rad=4 * DEG).ok[0]
    r6 = reachability(arm, T[1:], lo, hi, margin_rad=6 * DEG)
    assert r6.reason[0] == 2 and np.isnan(r6.q_rad).all()


def test_results_do_not_depend_on_chunking(iiwa, arm):
    rng = np.random.default_rng(6)
    q0 = rng.uniform(iiwa.lower_rad - 0.3, iiwa.upper_rad + 0.3, (300, 7))
    T = np.concatenate([fk(iiwa, q0), np.tile(np.eye(4), (2, 1, 1))])
    T[-2:, 0, 3] = 3.0
    lo, hi = iiwa.lower_rad, iiwa.upper_rad
    a = reachability(arm, T, lo, hi, n_psi=36)
    b = reachability(arm, T, lo, hi, n_psi=36, chunk_size=7)
    c = reachability(arm, T[::-1], lo, hi, n_psi=36, chunk_size=100)
    assert set(np.unique(a.reason)) == {0, 1, 2}
    for other, order in ((b, slice(None)), (c, slice(None, None, -1))):
        np.testing.assert_array_equal(a.reason, other.reason[order])
        np.testing.assert_allclose(a.margin_rad, other.margin_rad[order], atol=1e-12)
        np.testing.assert_allclose(a.q_rad, other.q_rad[order], atol=1e-9)
    np.testing.assert_allclose(arm.solve(T[:50], [0.3, 2.0]), arm.solve(T[:50], [0.3, 2.0], chunk_size=3))


# -- model checks and the numeric fallback -----------------------------------------------------


@pytest.mark.parametrize("tilt", [0.0, 0.4])
def test_the_float32_sweep_keeps_the_float64_answers(iiwa, tilt, monkeypatch):
    """The sweep ranks in float32: verdicts and exact margins match a float64 sweep, for the
    orthogonal (Euler) groups and for tilted ones (the general split, with unmakeable rotations)."""
    import optcal.planners.reachability.spherical_arm_ik as ik

    rng = np.random.default_rng(12)
    chain = reframed(iiwa, rng, tilt)
    arm = SphericalArm.from_chain(chain)
    lo, hi = chain.lower_rad, chain.upper_rad
    T = fk(chain, rng.uniform(lo - 15 * DEG, hi + 15 * DEG, (400, 7)))
    fast = reachability(arm, T, lo, hi, margin_rad=2 * DEG)
    monkeypatch.setattr(ik, "SWEEP_DTYPE", np.float64)
    exact = reachability(arm, T, lo, hi, margin_rad=2 * DEG)
    assert 50 < fast.ok.sum() < 400
    np.testing.assert_array_equal(fast.reason, exact.reason)
    # float32 may keep another grid solution whose margin is within its rounding of the best
    np.testing.assert_allclose(fast.margin_rad[fast.ok], exact.margin_rad[exact.ok], atol=1e-6)
    dp, dR = pose_errors(chain, fast.q_rad[fast.ok], T[fast.ok])
    np.testing.assert_array_less(np.maximum(dp, dR), 1e-9)


def test_chains_outside_the_class_are_refused_with_the_reason(iiwa):
    with pytest.raises(ModelError, match="has 6 joints"):
        SphericalArm.from_chain(load_registered_chain("ar601m-leg"))
    offset = iiwa.placements.copy()
    offset[2, 0, 3] = 0.03  # axis 3 moved 3 cm sideways
    with pytest.raises(ModelError, match="axes 1-3 do not meet in one point"):
        SphericalArm.from_chain(dataclasses.replace(iiwa, placements=offset))
    parallel = iiwa.axes.copy()
    parallel[5] = [0.0, 0.0, 1.0]  # axis 6 along axis 5
    with pytest.raises(ModelError, match="axes 5 and 6 are parallel"):
        SphericalArm.from_chain(dataclasses.replace(iiwa, axes=parallel))


def test_measurer_reachability_picks_the_method(iiwa):
    rng = np.random.default_rng(7)
    q0 = rng.uniform(iiwa.lower_rad + 0.3, iiwa.upper_rad - 0.3, (3, 7))
    r, method = measurer_reachability(iiwa, fk(iiwa, q0), iiwa.lower_rad, iiwa.upper_rad, n_psi=36, seed=1)
    assert method.startswith("closed-form") and r.ok.all()
    offset = iiwa.placements.copy()
    offset[5, 0, 3] = 0.02  # wrist offset: no closed form
    other = dataclasses.replace(iiwa, placements=offset)
    r, method = measurer_reachability(other, fk(other, q0), other.lower_rad, other.upper_rad, n_seeds=3)
    assert method == "numeric" and r.ok.all()
    with pytest.raises(TypeError, match="n_sweeps"):
        measurer_reachability(iiwa, fk(iiwa, q0), iiwa.lower_rad, iiwa.upper_rad, n_sweeps=3)


def test_numeric_fallback_agrees_with_the_closed_form(iiwa, arm):
    rng = np.random.default_rng(8)
    lo, hi = iiwa.lower_rad, iiwa.upper_rad
    q_in = rng.uniform(lo + 10 * DEG, hi - 10 * DEG, (12, 7))
    q_lim = rng.uniform(lo + 10 * DEG, hi - 10 * DEG, (4, 7))
    q_lim[:, 3] = np.deg2rad([124.0, -130.0, 140.0, -150.0])
    far = np.tile(np.eye(4), (4, 1, 1))
    far[:, :3, 3] = [[2.0, 0.0, 0.4], [0.0, 1.5, 1.0], [-1.0, -1.0, -0.5], [0.3, 0.2, 2.3]]
    T = np.concatenate([fk(iiwa, q_in), fk(iiwa, q_lim), far])
    closed = reachability(arm, T, lo, hi)
    numeric = numeric_reachability(iiwa, T, lo, hi, n_seeds=4, seed=0)
    np.testing.assert_array_equal(closed.reason, [0] * 12 + [2] * 4 + [1] * 4)
    np.testing.assert_array_equal(numeric.reason, closed.reason)
    q = numeric.q_rad[:12]
    dp, dR = pose_errors(iiwa, q, T[:12])
    np.testing.assert_array_less(dp, 1e-6)
    np.testing.assert_array_less(dR, 1e-6)
    assert np.all((q >= lo) & (q <= hi))
    # each numeric solution is one of the closed form's, at its own elbow angle ...
    np.testing.assert_array_less(branch_of(arm, q)[1], 1e-5)
    # ... so the sweep's best is at least its margin less the grid loss
    np.testing.assert_array_less(margin_of(q, lo, hi) - grid_loss(arm, q, 72) - 1e-9, closed.margin_rad[:12])


def test_closed_form_and_numeric_ik_agree_on_1000_random_targets(iiwa, arm):
    """Reachability verdicts of the two methods on 1e3 targets: 800 made by the arm from
    configurations up to 20 degrees beyond its limits, 200 random poses in a box around it.
    A disagreement must be one method's known weakness, shown by the other's evidence: a
    numeric miss (more seeds find the solution), or a closed-form miss between grid elbow
    angles (the numeric solution's margin is below the grid's loss there)."""
    rng = np.random.default_rng(3)
    lo, hi = iiwa.lower_rad, iiwa.upper_rad
    T = np.tile(np.eye(4), (1000, 1, 1))
    T[:800] = fk(iiwa, rng.uniform(lo - 20 * DEG, hi + 20 * DEG, (800, 7)))
    T[800:, :3, :3] = exp_so3(rng.normal(size=(200, 3)))
    T[800:, :3, 3] = rng.uniform([-1.5, -1.5, -1.0], [1.5, 1.5, 2.0], (200, 3))
    closed = reachability(arm, T, lo, hi)
    numeric = numeric_reachability(iiwa, T, lo, hi, n_seeds=8, seed=0)
    assert min(np.bincount(closed.reason, minlength=3)) > 100  # all three verdicts well represented
    differ = np.flatnonzero(closed.reason != numeric.reason)
    assert differ.size <= 5, f"{differ.size} of 1000 verdicts differ"
    for i in differ:
        if closed.ok[i]:
            again = numeric_reachability(iiwa, T[i : i + 1], lo, hi, n_seeds=64, seed=1)
            assert again.ok[0], f"target {i}: the closed form's solution is not found by 64 seeds"
        else:
            assert numeric.ok[i] and closed.reason[i] == 2, f"target {i}"
            q = numeric.q_rad[i : i + 1]
            assert numeric.margin_rad[i] <= grid_loss(arm, q, 72)[0] + 1e-9, f"target {i}"
    ok = numeric.ok
    dp, dR = pose_errors(iiwa, numeric.q_rad[ok], T[ok])
    np.testing.assert_array_less(dp, 1e-6)
    np.testing.assert_array_less(dR, 1e-6)
    assert np.all((numeric.q_rad[ok] >= lo) & (numeric.q_rad[ok] <= hi))


def test_inputs_are_checked(iiwa, arm):
    T = fk(iiwa, np.zeros((1, 7)))
    with pytest.raises(ValueError, match=r"shape \(N, 4, 4\)"):
        arm.solve(T[0], [0.0])
    with pytest.raises(ValueError, match="psi_rad"):
        arm.solve(T, [[0.0]])
    bad = T.copy()
    bad[0, :3, :3] *= 1.01
    with pytest.raises(ValueError, match="not a rigid transform"):
        reachability(arm, bad, iiwa.lower_rad, iiwa.upper_rad)
    with pytest.raises(ValueError, match="lower_rad and upper_rad"):
        reachability(arm, T, iiwa.lower_rad[:6], iiwa.upper_rad)
    with pytest.raises(ValueError, match="2 \\* margin_rad"):
        reachability(arm, T, iiwa.lower_rad, iiwa.upper_rad, margin_rad=2.5)
    free = iiwa.upper_rad.copy()
    free[6] = np.inf
    for method in (reachability, numeric_reachability):
        with pytest.raises(ValueError, match="joint 7: the limits must be finite"):
            method(arm if method is reachability else iiwa, T, iiwa.lower_rad, free)
