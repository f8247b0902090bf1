"""Issue 24: without [plan] home_deg the session is bolted at a design pose of the largest group that
feasible moves link (bolted in a small group, every other pose looked unreachable: swapped or dropped)."""

from __future__ import annotations

import numpy as np

from optcal.files.measurement_file import read_poses
from optcal.files.setup_file import read_setup_file
from optcal.planners.session.resume import measurer_columns
from optcal.planners.session.session_arm import branch_of, closed_form, session_arm
from optcal.planners.session.session_chaining import _home_in_main_group
from optcal.planners.session.session_settings import session_settings_of
from tests.helpers import EXAMPLE


def test_home_moves_into_the_largest_linked_group():
    setup = read_setup_file(EXAMPLE)
    plan = read_poses(EXAMPLE.parent / "plan.csv", setup.chain.joint_names)
    a = measurer_columns(setup, plan)
    branch, _ = branch_of(closed_form(setup), a[0])
    arm = session_arm(setup, session_settings_of(setup), branch)
    q = plan.q_rad[:4]
    psi = arm.arm.arm_angle(a[:4])
    Q, P = np.vstack([q[:1], q]), np.concatenate([psi[:1], psi])  # node 0: home, bolted at design pose 0
    D = np.full((5, 5), np.inf)
    np.fill_diagonal(D, 0.0)
    D[0, 1] = D[1, 0] = 0.0  # home and its own pose: a group of two
    for i, j in ((2, 3), (3, 4), (2, 4)):  # the other three link each other
        D[i, j] = D[j, i] = 1.0
    Q2, P2, D2, home_pose = _home_in_main_group(setup, arm, Q, P, D, 0)
    centre = 0.5 * (setup.chain.lower_rad + setup.chain.upper_rad)
    assert home_pose == 1 + int(np.argmin(np.abs(q[1:] - centre).max(axis=1)))  # nearest the centre there
    np.testing.assert_array_equal(Q2[0], q[home_pose])
    assert P2[0] == psi[home_pose] and D2[0, 1 + home_pose] == 0.0  # bolted at that pose, measured first
    np.testing.assert_array_equal(D2[1:, 1:], D[1:, 1:])  # the other moves stay as checked
    same = _home_in_main_group(setup, arm, Q2, P2, D2, home_pose)  # already in the largest group
    assert same[3] == home_pose and same[2] is D2


def test_a_design_whose_moves_fail_almost_everywhere_is_refused_saying_why():
    """Fewer than one move in ten feasible and fewer than a quarter of the poses linked to home: exit 2
    with the counts by reason and the fixes, never a setting already at its limit (clearance_mm 0)."""
    import pytest

    from optcal.planners.session.runnable_session import SessionError
    from optcal.planners.session.session_chaining import _give_up_early
    from optcal.planners.session.transition_check import TransitionCheck

    setup = read_setup_file(EXAMPLE.parent / "arm_setup.toml")
    N = 13  # home and 12 poses: 78 moves, 4 feasible
    D = np.full((N, N), np.inf)
    np.fill_diagonal(D, 0.0)
    for i, j in ((1, 2), (3, 4), (5, 6), (7, 8)):
        D[i, j] = D[j, i] = 1.0
    i, j = np.triu_indices(N, 1)
    ok = np.isfinite(D[i, j])
    reason = np.where(ok, "ok", np.where(np.arange(i.size) % 3, "joint limits", "out of reach"))
    graph = TransitionCheck(ok, reason, np.full(i.size, np.nan), np.zeros(i.size), np.zeros(i.size),
                            D[i, j], np.full(i.size, 2), 0)
    with pytest.raises(SessionError) as err:
        _give_up_early(setup, D, graph, 1)
    words = str(err.value)
    assert "only 4 of 78 moves between them are feasible" in words and "0 of the 12 poses link to home" in words
    assert "nearest fix" in words and "session=False" in words and "clearance_mm" not in words
    D[0, 1:] = D[1:, 0] = 1.0  # every pose links to home: repairs can help, no refusal
    _give_up_early(setup, D, graph, 1)
