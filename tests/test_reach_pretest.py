"""The elbow sweep's pretest (issue 28): libm-free bounds pick the elements that may hold each
maximum, and only those are computed exactly; the verdicts, margins and solutions stay the full
sweep's, bit for bit."""

import numpy as np
import pytest

from optcal.kinematics.chain import load_registered_chain
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.reachability import elbow_sweep, spherical_group
from optcal.planners.reachability.ik_vectors import ATAN_APPROX_TOL, abs_atan2_approx
from optcal.planners.reachability.reachability import check_joint_limits
from optcal.planners.reachability.spherical_arm_ik import SWEEP_DTYPE, SphericalArm

DEG = np.pi / 180.0
PSI = np.linspace(-np.pi, np.pi, 72, endpoint=False)


@pytest.fixture(scope="module")
def iiwa():
    return load_registered_chain("iiwa14")


@pytest.fixture(scope="module")
def flange_poses(iiwa):
    """Flange poses of random configurations, a sixth of them with the shoulder or the wrist locked
    (q2 or q6 at 0: some psi then lock a group) and a sixth near the limits (the limits decide)."""
    rng = np.random.default_rng(7)
    q = rng.uniform(iiwa.lower_rad, iiwa.upper_rad, (1500, 7))
    q[:250, 1] = 0.0
    q[250:500, 5] = 0.0
    q[500:750] = np.clip(q[500:750] * 1.3, iiwa.lower_rad, iiwa.upper_rad)
    return fk(iiwa, q)


def test_abs_atan2_approx_stays_within_its_tolerance():
    rng = np.random.default_rng(0)
    for dtype in (np.float32, np.float64):
        y, x = ((rng.standard_normal(200_000) * 10.0 ** rng.uniform(-8, 3, 200_000)).astype(dtype) for _ in range(2))
        edges = np.array([0.0, -0.0, 1.0, -1.0, 1e-30, -1e-30], dtype)
        y, x = np.concatenate([y, np.repeat(edges, 6)]), np.concatenate([x, np.tile(edges, 6)])
        approx, exact = abs_atan2_approx(y, x), np.abs(np.arctan2(y, x))
        assert approx.dtype == dtype
        both_zero = (y == 0) & (x == 0)
        assert np.isnan(approx[both_zero]).all()
        err = np.abs(approx[~both_zero].astype(float) - exact[~both_zero])
        assert err.max() < ATAN_APPROX_TOL / 5  # the polynomial's 1.2e-5: room left for rounding


def _sweep_values(arm, T, q4_v0):
    prep = arm._prepare(T, q4_v0)
    with np.errstate(invalid="ignore"):
        return prep, arm._sweep_values(prep, PSI, SWEEP_DTYPE)


def test_margin_bound_is_within_tolerance_of_best_margin_with_its_lock_mask(iiwa, flange_poses):
    arm = SphericalArm.from_chain(iiwa)
    lo, hi, _ = check_joint_limits(iiwa.lower_rad, iiwa.upper_rad, 5 * DEG, 7)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    with np.errstate(invalid="ignore"):
        q4, v0 = arm._elbow_angles(flange_poses)
    live = np.flatnonzero(~np.isnan(q4).any(axis=1))[:400]
    _, vals = _sweep_values(arm, flange_poses[live], (q4[live], v0[live]))
    n_locked = 0
    for group, v, k in ((arm._shoulder, vals[:5], slice(0, 3)), (arm._wrist, vals[5:], slice(4, 7))):
        with np.errstate(invalid="ignore"):
            exact, lock = group.best_margin(v, mid[k], half[k])
            bound, bound_lock = group.margin_bound(v, mid[k], half[k])
        np.testing.assert_array_equal(bound_lock, lock)
        assert bound.dtype == exact.dtype == SWEEP_DTYPE
        assert np.abs(bound[~lock] - exact[~lock]).max() < ATAN_APPROX_TOL / 5
        n_locked += int(lock.sum())
    assert n_locked > 0  # the locked poses lock some elements: the exact recomputation is exercised
    not_euler = SphericalArm.from_chain(iiwa)._shoulder
    assert not_euler.margin_bound(vals[:5], mid[:3] + 0.1, half[:3]) is None  # off-centre limits: no bound


def _reach(arm, iiwa, T, pretest, tol, monkeypatch):
    monkeypatch.setattr(elbow_sweep, "PRETEST", pretest)
    monkeypatch.setattr(elbow_sweep, "ATAN_APPROX_TOL", tol)
    return elbow_sweep.reachability(arm, T, iiwa.lower_rad, iiwa.upper_rad, margin_rad=5 * DEG)


def test_the_pretest_gives_the_full_sweeps_answers_bit_for_bit(iiwa, flange_poses, monkeypatch):
    arm = SphericalArm.from_chain(iiwa)
    full = _reach(arm, iiwa, flange_poses, False, ATAN_APPROX_TOL, monkeypatch)
    assert 0 < full.ok.sum() < full.ok.size and (full.reason == 2).any()  # both verdicts are tested

    def same(r):
        return all(getattr(r, f).tobytes() == getattr(full, f).tobytes() for f in ("ok", "q_rad", "margin_rad", "reason"))

    assert same(_reach(arm, iiwa, flange_poses, True, ATAN_APPROX_TOL, monkeypatch))
    # a bound that breaks its promise (atan t ~ t pi / 4: off by up to 0.07 rad) is caught
    monkeypatch.setattr(spherical_group, "abs_atan2_approx", _crude_abs_atan2)
    assert not same(_reach(arm, iiwa, flange_poses, True, ATAN_APPROX_TOL, monkeypatch))


def _crude_abs_atan2(y, x):
    ay, ax = np.abs(y), np.abs(x)
    p = np.minimum(ay, ax) / np.maximum(ay, ax) * (np.pi / 4)
    p = np.where(ay > ax, np.pi / 2 - p, p)
    return np.where(x < 0, np.pi - p, p)
