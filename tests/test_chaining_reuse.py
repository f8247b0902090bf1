"""The chaining's second round of shortcuts (issue 28): what is computed once and reused, and the
pairs not measured, give the plain computation's numbers bit for bit.

Each shortcut is held against the computation it replaces, on inputs where it does work: the
limb's side of move grids kept per (move, waypoint count) against grids solved afresh; the limb's
capsules placed once per waypoint against placing them per evaluation; the elbow table solved
once per pose against per row; capsule pairs left unmeasured by their bounding spheres against
every pair measured; a group's shortest moves first in ``linked_any`` against the full check; the
session's moves timed in one batch against one by one.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from optcal.files.setup_file import read_setup_file
from optcal.planners.clearance.capsule_clearance import min_clearance, segment_distance
from optcal.planners.session import leg_grids
from optcal.planners.session.elbow_states import elbow_table, pose_states
from optcal.planners.session.leg_grids import GridStore, LegCapsules, LegGrids
from optcal.planners.session.move_graph import linked_groups
from optcal.planners.session.session_arm import session_arm
from optcal.planners.session.session_settings import session_settings_of
from optcal.planners.session.timed_move import timed_moves
from optcal.planners.session.transition_check import check_transitions, linked_any
from tests.helpers import EXAMPLE


@pytest.fixture(scope="module")
def example():
    setup = read_setup_file(EXAMPLE)
    return setup, session_settings_of(setup)


def _poses(setup, n: int, seed: int) -> np.ndarray:
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    return lo + np.random.default_rng(seed).random((n, lo.size)) * (hi - lo)


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind == "f":
        return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))
    return bool(np.array_equal(a, b))


def test_kept_leg_grids_are_the_grids_solved_afresh(example, monkeypatch):
    setup, settings = example
    solved = []
    prepare = leg_grids.prepare_targets
    monkeypatch.setattr(leg_grids, "prepare_targets", lambda arm, T, b: solved.append(len(T)) or prepare(arm, T, b))
    for branch in (0, 5):  # both elbow signs
        arm = session_arm(setup, settings, branch)
        qa, qb = _poses(setup, 12, 1), _poses(setup, 12, 2)
        store = LegGrids(arm, qa, qb)
        rng = np.random.default_rng(branch)
        asked = kept = 0
        for _ in range(6):  # overlapping subsets, other orders, counts asked before and new ones
            moves = rng.choice(12, size=int(rng.integers(3, 10)), replace=False)
            m = rng.integers(3, 5, moves.size)
            before = sum(solved)
            got = store.of(moves).grid(m)
            kept += int(m.sum()) - (sum(solved) - before)
            fresh = LegGrids(arm, qa[moves], qb[moves]).grid(m)
            asked += int(m.sum())
            for x, y in zip(got[:3], fresh[:3], strict=True):
                assert _same(x, y)
            for x, y in zip(got[3], fresh[3], strict=True):
                for u, v in zip(x, y, strict=True) if isinstance(x, tuple) else [(x, y)]:
                    assert _same(u, v)
        assert asked / 4 < kept < asked  # rows served from the store, and rows solved for it
    monkeypatch.setattr(leg_grids, "MAX_KEPT_ROWS", 30)  # a full store solves afresh what it cannot keep
    store = LegGrids(arm, qa, qb)
    for moves, m in ((np.arange(6), np.full(6, 4)), (np.arange(3, 12), np.full(9, 4))):
        got, fresh = store.of(moves).grid(m), LegGrids(arm, qa[moves], qb[moves]).grid(m)
        assert _same(got[2], fresh[2]) and _same(got[3].coef, fresh[3].coef)


def test_the_limbs_capsules_placed_once_are_those_placed_per_evaluation(example):
    setup, settings = example
    arm = session_arm(setup, settings, 0, offset_rad=np.linspace(-0.02, 0.03, setup.chain.n_joints))
    q = _poses(setup, 400, 3)
    psi = np.random.default_rng(4).uniform(-np.pi, np.pi, q.shape[0])
    legs = LegCapsules(arm, q)
    rows = np.random.default_rng(5).permutation(q.shape[0])[:300]
    for shift in (0.0, 0.2, -0.2):  # the elbow band's three paths on one grid
        q_arm = arm.solve(q, psi + shift)
        plain = arm.evaluate(q, q_arm)
        for got, want in zip(arm.evaluate(q, q_arm, legs.at), plain, strict=True):
            assert _same(got, want)
        part = arm.evaluate(q[rows], q_arm[rows], lambda r: legs.at(rows[r]))  # a subset, other order
        for got, want in zip(part, plain, strict=True):
            assert _same(got, want[rows])
        assert np.isfinite(plain[1]).mean() > 0.2  # clearance measured on many rows


def test_the_elbow_table_solved_per_pose_is_the_table_solved_per_row(example):
    setup, settings = example
    for offset in (None, np.full(setup.chain.n_joints, 0.01)):
        arm = dataclasses.replace(session_arm(setup, settings, 4, offset_rad=offset), band_rad=0.0)
        q = _poses(setup, 12, 6)
        table = elbow_table(arm, q)
        Q = np.repeat(q, table.psi_rad.size, axis=0)
        margin, _, reason = arm.evaluate(Q, arm.solve(Q, np.tile(table.psi_rad, q.shape[0])))
        plain = reason.reshape(table.reason.shape) == "ok"
        assert _same(table.reason, reason.reshape(table.reason.shape))
        assert _same(table.margin_rad, np.where(plain, margin.reshape(plain.shape), -np.inf))
        assert 0.05 < plain.mean() < 0.95


def _capsules(rng, n: int, k: int) -> np.ndarray:
    a = rng.uniform(-0.5, 0.5, (n, k, 3))
    return np.stack([a, a + rng.normal(0.0, 0.2, (n, k, 3))], axis=2)


def test_pairs_left_unmeasured_cannot_be_the_closest(monkeypatch):
    rng = np.random.default_rng(7)
    A, B = _capsules(rng, 3000, 4), _capsules(rng, 3000, 8)
    B[:, 5] = B[:, 2]  # ties: the first pair of the least distance wins
    B[::3, 6] = A[::3, 1] + 0.001  # and one pair nearly touching, among many close ones
    rA, rB = rng.uniform(0.02, 0.08, 4), rng.uniform(0.02, 0.08, 8)
    rB[5], rB[7] = rB[2], rB[4]
    # rows where the closest pair's bound is tight but its upper bound loose: a point of A 0.1 m from
    # the end of a long segment of B along their line, a point of B 0.10002 m away (its bounds exact)
    far, o = np.arange(200), rng.uniform(-1.0, 1.0, (200, 1, 3))
    A[far], B[far] = A[far] + 10.0, B[far] - 10.0
    A[far, 3] = o + [[0.0, 0.0, 0.0], [1e-9, 0.0, 0.0]]
    B[far, 4] = o + [[0.0, 0.10002, 0.0], [0.0, 0.10002, 1e-9]]
    B[far, 7] = o + [[0.1, 0.0, 0.0], [1.1, 0.0, 0.0]]
    exclude = [(0, 0), (2, 7)]
    kk, ll = np.nonzero(~np.isin(np.arange(32).reshape(4, 8), [0, 23]))
    surface = segment_distance(A[:, kk], B[:, ll]) - (rA[kk] + rB[ll])  # every pair measured
    j = np.argmin(surface, axis=1)
    got = min_clearance(A, rA, B, rB, exclude=exclude)
    assert _same(got.distance_m, surface[np.arange(3000), j])
    assert _same(got.pair, np.stack([kk[j], ll[j]], axis=1))
    assert np.sum(ll[j] == 2) > 20 and not np.any(ll[j] == 5)  # ties (capsules 2 and 5 of B) go to the first
    assert np.all(ll[j[far]] == 7)
    static = min_clearance(A, rA, B[0], rB, exclude=exclude)  # obstacles: one set for every pose
    s_surface = segment_distance(A[:, kk], B[0][ll]) - (rA[kk] + rB[ll])
    assert _same(static.distance_m, s_surface.min(axis=1))


def test_linked_any_with_the_shortest_moves_first_links_what_the_full_check_links(example):
    setup, settings = example
    arm = dataclasses.replace(session_arm(setup, settings, 0), band_rad=0.0)
    rng = np.random.default_rng(11)
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    q = np.clip(rng.uniform(lo + 0.3 * (hi - lo), hi - 0.3 * (hi - lo)) + rng.uniform(-0.7, 0.7, (40, lo.size)), lo, hi)
    psi, _, why = pose_states(arm, q)
    q, psi = q[why == "ok"][:12], psi[why == "ok"][:12]
    i, j = np.triu_indices(q.shape[0], 1)
    full = check_transitions(arm, q[i], q[j], psi[i], psi[j])
    group = rng.integers(0, 14, i.size)  # groups of a few moves each
    linked, _ = linked_any(arm, q[i], q[j], psi[i], psi[j], group, 14)
    expect = np.zeros(14, bool)
    expect[group[full.ok]] = True
    np.testing.assert_array_equal(linked, expect)
    # the batches matter: groups linked only by a move that is not among their two shortest
    length = np.abs(q[j] - q[i]).max(axis=1)
    late = [g for g in range(14) if expect[g] and not full.ok[np.flatnonzero(group == g)[np.argsort(length[group == g])[:2]]].any()]
    assert late and (~expect).any()


def test_moves_timed_in_one_batch_are_the_moves_timed_one_by_one(example):
    setup, settings = example
    arm = session_arm(setup, settings, 0)
    q = _poses(setup, 60, 8)
    psi, _, why = pose_states(arm, q)
    q, psi = q[why == "ok"][:7], psi[why == "ok"][:7]
    i, j = np.triu_indices(q.shape[0], 1)
    v = check_transitions(arm, q[i], q[j], psi[i], psi[j])
    batch = timed_moves(arm, q[i], q[j], psi[i], psi[j], v)
    assert 2 <= v.ok.sum() < v.ok.size
    for t in range(i.size):
        one = timed_moves(arm, q[i[t]][None], q[j[t]][None], psi[i[t] : i[t] + 1], psi[j[t] : j[t] + 1],
                          dataclasses.replace(v, **{f: getattr(v, f)[t : t + 1] for f in ("ok", "n_waypoints", "bend_rad")}))[0]
        if one is None or batch[t] is None:
            assert one is None and batch[t] is None
            continue
        (m1, w1), (m2, w2) = one, batch[t]
        for f in dataclasses.fields(w1):
            assert _same(getattr(w1, f.name), getattr(w2, f.name)), f.name
        for f in dataclasses.fields(m1.law):
            assert _same(getattr(m1.law, f.name), getattr(m2.law, f.name)), f.name
        assert _same(m1.pace.rho, m2.pace.rho)


def test_grids_kept_across_the_branch_ranking_give_each_branch_its_groups(example):
    setup, settings = example
    rng = np.random.default_rng(12)
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    q = np.clip(rng.uniform(lo + 0.3 * (hi - lo), hi - 0.3 * (hi - lo)) + rng.uniform(-1.0, 1.0, (30, lo.size)), lo, hi)
    store = GridStore()
    for branch in (0, 1, 3):  # one elbow sign: each branch its own feasible nodes, one store
        arm = dataclasses.replace(session_arm(setup, settings, branch), resolution_rad=np.deg2rad(5.0), band_rad=0.0)
        psi, _, why = pose_states(arm, q)
        rows = np.flatnonzero(why == "ok")[branch : branch + 10]
        kept = linked_groups(arm, q[rows], psi[rows], store, rows)
        np.testing.assert_array_equal(kept, linked_groups(arm, q[rows], psi[rows]))
    assert store.rows > 0
    for (key, m), (s, q_leg, _) in store.items():  # each grid kept under its move's key: that move's
        a, b = key >> 32, key & 0xFFFFFFFF
        assert _same(q_leg, q[a] + (np.arange(m) / (m - 1.0))[:, None] * (q[b] - q[a])) and s.size == m
