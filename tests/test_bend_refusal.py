"""The chaining's shortcuts of issue 28 give the full check's answers, number for number.

Each shortcut is compared with the plain computation it replaces: every bend of
``ELBOW_BENDS_RAD`` checked on every move it fails, all pairs of nodes checked for the
groups, every branch ranked, both elbow branches prepared; on moves where the shortcut
does work (bends refused, moves skipped), so a wrong shortcut shows.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from optcal.files.setup_file import read_setup_file
from optcal.planners.session.bend_paths import BendRefusal, coarse_counts
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.move_graph import components, linked_groups, move_times
from optcal.planners.session.path_check import VERDICT_FIELDS, check_paths, path_points
from optcal.planners.session.session_arm import branch_solution, prepare_targets, session_arm
from optcal.planners.session.session_branch import choose_branch
from optcal.planners.session.session_settings import session_settings_of
from optcal.planners.session.transition_check import ELBOW_BENDS_RAD, check_transitions, elbow_change_rad
from tests.helpers import EXAMPLE


@pytest.fixture(scope="module")
def example():
    setup = read_setup_file(EXAMPLE)
    return setup, session_settings_of(setup)


def _nodes(setup, arm, n: int, seed: int, spread_rad: float):
    """Up to n random poses feasible on the arm's branch within ``spread_rad`` of a random centre."""
    rng = np.random.default_rng(seed)
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    centre = rng.uniform(lo + 0.3 * (hi - lo), hi - 0.3 * (hi - lo))
    q = np.clip(centre + rng.uniform(-spread_rad, spread_rad, (4 * n, lo.size)), lo, hi)
    psi, _, why = pose_states(arm, q)
    return q[why == "ok"][:n], psi[why == "ok"][:n]


def _every_bend(arm, qa, qb, psi_a, psi_b):
    """The plain check: each bend in turn on every move no earlier bend kept (the whole verdict of each)."""
    dpsi = elbow_change_rad(psi_a, psi_b)
    verdict = check_paths(arm, qa, qb, psi_a, dpsi, np.zeros(qa.shape[0]))
    bend = np.zeros(qa.shape[0])
    left = np.flatnonzero(~verdict.ok)
    for c in ELBOW_BENDS_RAD[1:]:
        v = check_paths(arm, qa[left], qb[left], psi_a[left], dpsi[left], np.full(left.size, c))
        for name in VERDICT_FIELDS:
            getattr(verdict, name)[left[v.ok]] = getattr(v, name)[v.ok]
        bend[left[v.ok]] = c
        left = left[~v.ok]
    return verdict, bend


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind == "f":
        return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))
    return bool(np.array_equal(a, b))


def test_check_transitions_gives_the_verdicts_of_every_bend_on_every_move(example):
    setup, settings = example
    arm = session_arm(setup, settings, 0)
    q, psi = _nodes(setup, arm, 10, seed=3, spread_rad=0.9)
    i, j = np.triu_indices(q.shape[0], 1)
    v = check_transitions(arm, q[i], q[j], psi[i], psi[j])
    ref, bend = _every_bend(arm, q[i], q[j], psi[i], psi[j])
    for name in VERDICT_FIELDS:
        assert _same(getattr(v, name), getattr(ref, name)), name
    assert _same(v.bend_rad, bend)
    # the case it shortcuts is there: moves that fail straight, some a bend keeps, some none
    assert (~v.ok).sum() >= 10 and np.any(v.bend_rad[v.ok] != 0) and (~v.ok).any()


def test_a_refused_bend_is_one_the_full_check_fails(example):
    setup, settings = example
    arm = session_arm(setup, settings, 2)
    q, psi = _nodes(setup, arm, 12, seed=5, spread_rad=1.0)
    i, j = np.triu_indices(q.shape[0], 1)
    qa, qb, psi_a, dpsi = q[i], q[j], psi[i], elbow_change_rad(psi[i], psi[j])
    refusal = BendRefusal(arm, qa, qb, psi_a, dpsi)
    moves = np.arange(i.size)
    refused = kept = 0
    for c in ELBOW_BENDS_RAD:
        no = refusal.refused(moves, float(c))
        full = check_paths(arm, qa, qb, psi_a, dpsi, np.full(i.size, c))
        assert not np.any(no & full.ok), f"bend {c}: refused a move the full check keeps"
        assert np.all(full.n_waypoints[no] == 0)  # where refused, the full check fails in its coarse pass
        refused, kept = refused + int(no.sum()), kept + int(full.ok.sum())
    assert refused >= 50 and kept >= 10  # both sides of the rule are exercised


def test_feasibility_only_checks_keep_every_feasible_move_and_its_numbers(example):
    setup, settings = example
    arm = session_arm(setup, settings, 0)
    q, psi = _nodes(setup, arm, 10, seed=3, spread_rad=0.9)
    i, j = np.triu_indices(q.shape[0], 1)
    dpsi = elbow_change_rad(psi[i], psi[j])
    for c in ELBOW_BENDS_RAD[:2]:
        full = check_paths(arm, q[i], q[j], psi[i], dpsi, np.full(i.size, c))
        fast = check_paths(arm, q[i], q[j], psi[i], dpsi, np.full(i.size, c), only_ok=True)
        assert _same(fast.ok, full.ok)
        for name in ("min_margin_rad", "min_clearance_m", "duration_s", "n_waypoints"):
            assert _same(getattr(fast, name)[full.ok], getattr(full, name)[full.ok]), name
    assert full.ok.any() and (~full.ok).any()


def test_linked_groups_are_the_groups_of_every_move(example):
    setup, settings = example
    arm = session_arm(setup, settings, 0)
    coarse = dataclasses.replace(arm, resolution_rad=np.deg2rad(5.0), band_rad=0.0, acceleration_rad_s2=None)
    for seed, spread in ((3, 1.2), (11, 1.5)):
        q, psi = _nodes(setup, coarse, 14, seed=seed, spread_rad=spread)
        D, _ = move_times(coarse, q, psi)
        expect = components(np.isfinite(D))
        np.testing.assert_array_equal(linked_groups(coarse, q, psi), expect)
        assert 1 < np.unique(expect).size < q.shape[0]  # some moves link, not all: groups to find


def test_the_branch_ranking_picks_what_ranking_every_branch_fully_picks(example):
    setup, settings = example
    q, _ = _nodes(setup, session_arm(setup, settings, 0), 10, seed=4, spread_rad=1.0)
    arm, psi, _, _ = choose_branch(setup, settings, q, np.arange(1))
    keys = []
    for b in range(8):  # the ranking before issue 28: every branch, all pairs of its feasible nodes
        a = session_arm(setup, settings, b)
        p, qa, w = pose_states(a, q)
        ok = w == "ok"
        if not ok[0] or ok.sum() < 2:
            keys.append((False, 0, int(ok.sum()), 0.0))
            continue
        rows = np.flatnonzero(ok)
        meas = setup.planning_measurer()
        margin = float(np.sum(np.min(np.minimum(qa[rows] - meas.lower_rad, meas.upper_rad - qa[rows]), axis=1)))
        c = dataclasses.replace(a, resolution_rad=np.deg2rad(5.0), band_rad=0.0, acceleration_rad_s2=None, corners=())
        label = components(np.isfinite(move_times(c, q[rows], p[rows])[0]))
        keys.append((True, int(np.sum(label == label[0])), int(ok.sum()), margin))
    best = max(range(8), key=lambda b: (keys[b], -b))
    assert arm.branch == best
    assert len({k[1] for k in keys if k[0]}) > 1  # the branches differ in what they link: a real ranking
    np.testing.assert_array_equal(psi, pose_states(session_arm(setup, settings, best), q)[0])


def test_one_elbow_branch_prepared_gives_the_same_solutions(example):
    setup, settings = example
    rng = np.random.default_rng(0)
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    q = lo + rng.random((3000, lo.size)) * (hi - lo)
    for b in range(8):
        arm = session_arm(setup, settings, b)
        T = arm.flange_targets(q)
        psi = rng.uniform(-np.pi, np.pi, q.shape[0])
        both = branch_solution(arm.arm, T, b, psi, prepare_targets(arm.arm, T))
        assert prepare_targets(arm.arm, T, b).coef.shape[1] == 1
        assert _same(branch_solution(arm.arm, T, b, psi), both)
        assert _same(branch_solution(arm.arm, None, b, psi, prepare_targets(arm.arm, T, b)), both)
    assert 0.3 < np.isfinite(both).all(axis=1).mean() < 1.0  # in and out of reach both tested


def test_a_coarse_failure_is_the_first_failing_waypoint_of_the_coarse_grid(example):
    setup, settings = example
    arm = dataclasses.replace(session_arm(setup, settings, 0), band_rad=0.0)
    q, psi = _nodes(setup, arm, 16, seed=1, spread_rad=0.8)
    i, j = np.triu_indices(q.shape[0], 1)
    qa, qb, psi_a, dpsi = q[i], q[j], psi[i], elbow_change_rad(psi[i], psi[j])
    v = check_paths(arm, qa, qb, psi_a, dpsi, np.zeros(i.size))
    # the reference: every waypoint of the coarse grid evaluated in full, the first failure of each move
    m = coarse_counts(np.abs(qb - qa).max(axis=1), arm.resolution_rad)
    idx, s, q_leg, q_arm = path_points(arm, qa, qb, psi_a, dpsi, np.zeros(i.size), m)
    _, _, why = arm.evaluate(q_leg, q_arm)
    coarse = np.flatnonzero(v.n_waypoints == 0)
    decided_later = 0  # clearance fails first, a clearance-free reason later on the same move
    for t in coarse:
        rows = np.flatnonzero(idx == t)
        bad = rows[why[rows] != "ok"]
        assert v.reason[t] == why[bad[0]] and v.fail_fraction[t] == s[bad[0]]
        decided_later += "clearance" in why[bad[0]] and any("clearance" not in w for w in why[bad[1:]])
    assert coarse.size >= 20 and decided_later >= 2


def _shortcut_saves(example, monkeypatch, name: str, plain, bends: int, fields: tuple[str, ...]) -> int:
    """Feasibility-only checks of the moves among 10 poses with ``path_check.<name>`` as it is and as ``plain``
    (the shortcut off), for the first ``bends`` bends: the same verdicts and the same ``fields`` of the
    feasible moves, never more waypoints; returns the waypoints the shortcut saved."""
    import optcal.planners.session.path_check as path_check

    setup, settings = example
    arm = session_arm(setup, settings, 0)
    assert arm.band_rad > 0
    q, psi = _nodes(setup, arm, 10, seed=3, spread_rad=0.9)
    i, j = np.triu_indices(q.shape[0], 1)
    dpsi = elbow_change_rad(psi[i], psi[j])
    shortcut = getattr(path_check, name)
    saved = 0
    for c in ELBOW_BENDS_RAD[:bends]:
        bend = np.full(i.size, c)
        monkeypatch.setattr(path_check, name, plain(shortcut))
        every = check_paths(arm, q[i], q[j], psi[i], dpsi, bend, only_ok=True)
        monkeypatch.setattr(path_check, name, shortcut)
        fast = check_paths(arm, q[i], q[j], psi[i], dpsi, bend, only_ok=True)
        assert _same(fast.ok, every.ok)
        for field in fields:
            assert _same(getattr(fast, field)[every.ok], getattr(every, field)[every.ok]), field
        saved += every.n_points_checked - fast.n_points_checked
        assert fast.n_points_checked <= every.n_points_checked
    return saved


def test_a_move_failing_on_a_refined_grid_is_not_refined_further(example, monkeypatch):
    """Feasibility-only checks stop refining a move once a waypoint of its grid fails a clearance-free reason
    (it fails at any resolution): the verdicts and the feasible moves' numbers of refining every move to
    the end, for fewer waypoints (the moves it stops are there)."""
    fields = ("min_margin_rad", "min_clearance_m", "duration_s", "n_waypoints")
    saved = _shortcut_saves(
        example, monkeypatch, "_failing", lambda _: lambda session, idx, q_leg, q_arm, among: np.zeros(among.size, bool),
        2, fields,
    )
    assert saved > 0  # some moves stopped early


def test_the_band_is_checked_only_on_moves_still_feasible(example, monkeypatch):
    """Feasibility-only checks take each end of the elbow band only on the moves no waypoint fails yet: the
    verdicts and the feasible moves' numbers of checking the band on every move, for fewer waypoints."""
    fields = ("min_margin_rad", "min_clearance_m", "duration_s", "n_waypoints", "speed_only_s")
    saved = _shortcut_saves(
        example, monkeypatch, "_band_verdict", lambda restricted: lambda *args: restricted(*args[:5]), 3, fields
    )
    assert saved > 0  # moves failing before the band (or at its first end) were not taken to its ends
