"""Prior corners: a pose or move that holds on the nominal model but not on a robot the prior allows is refused.

Known answers: with a prior on one joint offset only, the corners are that offset at
± k prior stds and nothing else; a tool prior moves the tool frame in its own axes;
the robust verdict at a pose is exactly the AND of the verdicts on the nominal model and
on those two robots built by hand (the measurer at the same elbow angle).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from optcal.kinematics.rigid_motion import frame_error
from optcal.planners.pool.feasible_pool import feasible_pool
from optcal.planners.pool.prior_corners import corner_setup, prior_corners
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.session_arm import CORNER, session_arm
from optcal.planners.session.session_settings import session_settings_of
from tests.helpers import leg_setup

K, STD_DEG = 3.0, 2.0


def _setup(k: float = K, **tables):
    return leg_setup(offsets={"prior_std_deg": {"q4": STD_DEG}}, plan={"robust_k": k}, **tables)


def test_a_prior_on_one_offset_gives_that_offset_at_plus_and_minus_k_stds():
    setup = _setup()
    pc = prior_corners(setup, K)
    assert pc.names == ("offset.q4",) and pc.n_corners == 2
    got = sorted(np.rad2deg([pc.offsets_rad(setup, c) for c in range(2)])[:, 3])
    np.testing.assert_allclose(got, [-K * STD_DEG, K * STD_DEG], atol=1e-12)
    assert all(np.count_nonzero(pc.offsets_rad(setup, c)) == 1 for c in range(2))
    assert pc.energy == pytest.approx(1.0)
    assert prior_corners(setup, 0.0).n_corners == 0  # k = 0: the nominal only
    assert prior_corners(leg_setup(), K).n_corners == 0  # no prior: nothing stated, nothing moved


def test_a_tool_prior_moves_the_tool_frame_in_its_own_axes():
    setup = leg_setup(tool={**leg_setup().raw["tool"], "prior_std_xyz_mm": [0.0, 0.0, 4.0]})
    pc = prior_corners(setup, K)
    assert pc.names == ("tool.z",) and pc.n_corners == 2
    for c in range(2):
        T = corner_setup(setup, pc.names, pc.theta[c]).tool.T_nominal
        dz = pc.theta[c][0]
        np.testing.assert_allclose(abs(dz), K * 4e-3, rtol=1e-12)
        np.testing.assert_allclose(T, setup.tool.T_nominal @ frame_error([0, 0, dz], [0, 0, 0]), atol=1e-15)


def test_the_robust_verdict_at_a_pose_is_the_nominal_and_both_corners_built_by_hand():
    setup = _setup()
    settings = session_settings_of(setup)
    robust = session_arm(setup, settings, branch=1)
    nominal = dataclasses.replace(robust, corners=())
    assert len(robust.corners) == 2
    q = np.random.default_rng(0).uniform(setup.chain.lower_rad, setup.chain.upper_rad, (300, 6))
    psi, q_arm, why = pose_states(dataclasses.replace(nominal, band_rad=0.0), q)
    rows = np.flatnonzero(why == "ok")
    q, q_arm, psi = q[rows], q_arm[rows], psi[rows]
    _, _, why_robust = robust.evaluate(q, q_arm)
    by_hand = np.ones(rows.size, bool)
    for sign in (1.0, -1.0):
        dq = np.zeros(6)
        dq[3] = sign * np.deg2rad(K * STD_DEG)
        arm = dataclasses.replace(nominal, offset_rad=dq)
        by_hand &= arm.evaluate(q, arm.solve(q, psi))[2] == "ok"
    np.testing.assert_array_equal(why_robust == "ok", by_hand)
    refused = why_robust != "ok"
    assert refused.sum() >= 5, "some poses feasible at the nominal must fail on a corner"
    assert (~refused).sum() >= 5, "poses with margin for the prior's robots must be kept"
    assert all(str(w).endswith(CORNER) for w in why_robust[refused])


def test_the_pool_keeps_only_candidates_every_prior_corner_can_follow():
    robust, plain = feasible_pool(_setup(), 600, seed=0), feasible_pool(_setup(k=0.0), 600, seed=0)
    assert set(robust.index) < set(plain.index)
    refused = [n for words, n in robust.summary.failed.items() if "prior allows" in words]
    assert refused and refused[0] == plain.summary.feasible - robust.summary.feasible
