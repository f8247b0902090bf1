"""The move checks' shortcuts (issue 28): the same verdicts as the full check for less work."""

from __future__ import annotations

import numpy as np

from optcal.files.setup_file import read_setup_file
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.session_arm import session_arm
from optcal.planners.session.session_settings import session_settings_of
from optcal.planners.session.transition_check import ELBOW_BENDS_RAD, check_transitions, linked_any
from tests.helpers import EXAMPLE


def _moves(n_poses: int, seed: int, spread_rad: float = 0.4):
    """Random feasible poses of the example (on branch 0), within ``spread_rad`` of a random
    centre (moves short enough to check quickly), and every move between them."""
    setup = read_setup_file(EXAMPLE)
    arm = session_arm(setup, session_settings_of(setup), 0)
    rng = np.random.default_rng(seed)
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    centre = rng.uniform(lo + 0.3 * (hi - lo), hi - 0.3 * (hi - lo))
    q = np.clip(centre + rng.uniform(-spread_rad, spread_rad, (24, lo.size)), lo, hi)
    psi, _, why = pose_states(arm, q)
    q, psi = q[why == "ok"][:n_poses], psi[why == "ok"][:n_poses]
    i, j = np.triu_indices(q.shape[0], 1)
    return arm, q, psi, i, j


def test_linked_any_answers_what_the_full_check_answers_per_group():
    arm, q, psi, i, j = _moves(6, seed=7)
    assert q.shape[0] == 6
    full = check_transitions(arm, q[i], q[j], psi[i], psi[j])
    # the case it shortcuts is there: some moves fail straight and some need a bend
    assert (~full.ok).any() and full.ok.any()
    assert np.any(full.bend_rad[full.ok] != 0.0)
    # group by the move's first node: is node a linked to any later node
    linked, checked = linked_any(arm, q[i], q[j], psi[i], psi[j], i, q.shape[0])
    expect = np.zeros(q.shape[0], bool)
    expect[i[full.ok]] = True
    np.testing.assert_array_equal(linked, expect)
    assert 0 < checked < full.n_points_checked  # less work for the same answer
    # one group per move: the same verdict move by move
    one, _ = linked_any(arm, q[i], q[j], psi[i], psi[j], np.arange(i.size), i.size)
    np.testing.assert_array_equal(one, full.ok)
    assert ELBOW_BENDS_RAD[0] == 0.0  # the straight path first: what a group with a straight link keeps


def test_no_moves_is_an_empty_verdict():
    arm, q, psi, i, _ = _moves(2, seed=7)
    v = check_transitions(arm, q[:0], q[:0], psi[:0], psi[:0])
    assert v.ok.shape == (0,) and v.n_points_checked == 0
    assert linked_any(arm, q[:0], q[:0], psi[:0], psi[:0], i[:0], 3)[0].tolist() == [False] * 3
