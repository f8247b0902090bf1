"""The branch margin along a move: |a2|, |a4|, |a6| stay [plan] branch_margin_deg from 0 at every waypoint.

Two moves of the demo setup found by a seeded search of pool pairs (the numbers are
the inputs, rounded): one whose straight path crosses the wrist singularity a6 = 0
(without the margin the check sees the jump as a branch change), one whose path dips to
a2 = 2 deg and passes without the margin. Both ends of both keep the margin; both moves
are refused with it, at a waypoint within the margin.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from optcal.planners.session.branch_margin import branch_margin
from optcal.planners.session.session_arm import BRANCH_JOINTS, session_arm
from optcal.planners.session.session_settings import session_settings_of
from optcal.planners.session.transition_check import check_transitions, path_points
from tests.helpers import leg_setup

MOVES = {  # branch, q_a [deg], q_b [deg], psi_a, psi_b [deg], the joint that dips (index of BRANCH_JOINTS)
    "crosses a6 = 0": (7, [-13.0, -22.4, -45.2, 101.9, 7.0, 15.1], [-1.3, 23.7, -71.8, 106.7, -28.4, -3.1],
                       -120, -165, 2),
    "dips to a2 = 2 deg": (3, [-23.9, -24.2, -26.2, 4.2, 8.0, -17.8], [7.4, -24.4, 25.2, 7.5, -11.1, 19.5],
                           -50, 25, 0),
}


def _arm(margin_deg: float, branch: int):
    setup = leg_setup(plan={"branch_margin_deg": margin_deg})
    return dataclasses.replace(session_arm(setup, session_settings_of(setup), branch), band_rad=0.0)


def _check(arm, qa, qb, pa, pb):
    r = np.deg2rad
    return check_transitions(arm, r(qa)[None], r(qb)[None], r([pa]), r([pb]))


@pytest.mark.parametrize("name", list(MOVES))
def test_a_move_whose_path_nears_a_branch_change_is_refused_though_its_ends_keep_the_margin(name):
    branch, qa, qb, pa, pb, dip = MOVES[name]
    arm = _arm(5.0, branch)
    r = np.deg2rad
    _, s, _, q_arm = path_points(arm, r(qa)[None], r(qb)[None], r([pa]), r([pb - pa]), np.zeros(1), np.array([801]))
    margin = np.rad2deg(np.abs(q_arm[:, BRANCH_JOINTS]))
    assert margin[0].min() >= 10 and margin[-1].min() >= 10  # both ends far from any branch change
    at = int(np.nanargmin(margin[:, dip]))
    assert margin[at, dip] < 3.0  # the straight path dips (or crosses)
    v = _check(arm, qa, qb, pa, pb)
    assert not v.ok[0] and v.reason[0] == "branch margin", v.reason
    near = int(np.argmin(np.abs(s - v.fail_fraction[0])))
    assert margin[near, dip] < 5.0 + 0.5  # refused where the path is within the margin (1/800 of s away)
    assert "branch_margin_deg" in v.words(0)


def test_without_the_margin_the_crossing_is_a_jump_and_the_dip_passes():
    branch, qa, qb, pa, pb, _ = MOVES["crosses a6 = 0"]
    assert _check(_arm(0.0, branch), qa, qb, pa, pb).reason[0] == "branch change"
    branch, qa, qb, pa, pb, _ = MOVES["dips to a2 = 2 deg"]
    assert _check(_arm(0.0, branch), qa, qb, pa, pb).ok[0]


def test_the_reported_least_branch_margin_is_the_paths_least_and_where_it_is():
    branch, qa, qb, pa, pb, dip = MOVES["dips to a2 = 2 deg"]
    r = np.deg2rad
    arm = _arm(5.0, branch)
    _, s, q_leg, q_arm = path_points(arm, r(qa)[None], r(qb)[None], r([pa]), r([pb - pa]), np.zeros(1), np.array([401]))
    got = branch_margin(arm, 10.0 * s, q_leg, q_arm)  # a 10 s move
    least = np.abs(q_arm[:, BRANCH_JOINTS])
    w = int(np.argmin(least[:, dip]))
    assert got.joint == "a2" and got.least_at_corners_rad is None
    np.testing.assert_allclose(got.least_rad, least[w, dip], rtol=1e-12)
    np.testing.assert_allclose(got.at_s, 10.0 * s[w], rtol=1e-12)
    assert got.to_json()["required_deg"] == pytest.approx(5.0)
    # with a prior, the corners' robots are in it too: never more margin than the model alone
    setup = leg_setup(offsets={"prior_std_deg": {"q4": 2.0}})
    robust = dataclasses.replace(session_arm(setup, session_settings_of(setup), branch), band_rad=0.0)
    with_corners = branch_margin(robust, 10.0 * s, q_leg, q_arm)
    assert with_corners.corners.n_corners == 2
    psi = arm.arm.arm_angle(q_arm)
    by_hand = [least.min()]
    for sign in (1.0, -1.0):  # the two corners built by hand: q4 at +- 3 prior stds, the same elbow angle
        dq = np.zeros(6)
        dq[3] = sign * np.deg2rad(3 * 2.0)
        other = dataclasses.replace(arm, offset_rad=dq)
        by_hand.append(np.nanmin(np.abs(other.solve(q_leg, psi)[:, BRANCH_JOINTS])))
    np.testing.assert_allclose(with_corners.least_at_corners_rad, min(by_hand), rtol=1e-12)
    assert with_corners.least_rad == got.least_rad
