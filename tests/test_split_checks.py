"""The chaining on both cores (issue 28): the moves' checks split between forked workers and the branch
ranking's branches ranked at once give the one-core computation's numbers bit for bit.

Each is held against the plain computation on inputs where it does work (feasible, refined and
failing moves; branches skipped and ranked), with the forks seen to happen; a broken join or skip
rule fails the same comparisons.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from optcal import forked_calls
from optcal.files.setup_file import read_setup_file
from optcal.planners.plan import plan_chaining, session_plan
from optcal.planners.session import session_branch, session_chaining, session_repair, split_checks
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.session_arm import session_arm
from optcal.planners.session.session_branch import choose_branch
from optcal.planners.session.session_chaining import chain_design
from optcal.planners.session.session_settings import session_settings_of
from optcal.planners.session.transition_check import TransitionCheck, check_transitions
from tests.fixture_cache import cached
from tests.helpers import EXAMPLE


@pytest.fixture(scope="module")
def example():
    setup = read_setup_file(EXAMPLE)
    return setup, session_settings_of(setup)


def _same(a: TransitionCheck, b: TransitionCheck) -> bool:
    for f in dataclasses.fields(TransitionCheck):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            if not (isinstance(y, np.ndarray) and x.dtype == y.dtype and x.shape == y.shape):
                return False
            if x.tobytes() != y.tobytes():  # bit for bit (NaNs of one pattern included)
                return False
        elif x != y:
            return False
    return True


def _moves(setup, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n moves: half between random poses (most fail), half short ones (most pass, refined)."""
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    rng = np.random.default_rng(seed)
    qa = lo + rng.random((n, lo.size)) * (hi - lo)
    qb = lo + rng.random((n, lo.size)) * (hi - lo)
    centre = 0.5 * (lo + hi)
    qa[n // 2 :] = centre + 0.25 * (qa[n // 2 :] - centre)
    qb[n // 2 :] = qa[n // 2 :] + rng.normal(0.0, 0.15, (n - n // 2, lo.size))
    return qa, np.clip(qb, lo, hi)


def test_a_split_check_is_the_one_check(example, monkeypatch, tmp_path):
    setup, settings = example
    arm = session_arm(setup, settings, 0)
    qa, qb = _moves(setup, 24, 3)
    rng = np.random.default_rng(4)
    pa, pb = rng.uniform(-1.0, 1.0, 24), rng.uniform(-1.0, 1.0, 24)
    full = check_transitions(arm, qa, qb, pa, pb)
    assert 0 < full.ok.sum() < full.ok.size and (full.n_waypoints > 3).any()  # it does work: both verdicts, refined

    def recorded(*a):
        (tmp_path / str(os.getpid())).touch()
        return check_transitions(*a)

    monkeypatch.setattr(split_checks, "check_transitions", recorded)
    monkeypatch.setattr(split_checks, "MIN_SPLIT", 8)
    monkeypatch.setattr(forked_calls, "available_cores", lambda: 2)
    split = split_checks.check_split(arm, qa, qb, pa, pb)
    assert len(list(tmp_path.iterdir())) == 2  # this process and a forked worker checked moves
    assert _same(split, full)
    parts = split_checks.parts_of(24, 2)  # a broken join (the parts' moves swapped) fails the comparison
    checks = [check_transitions(arm, qa[p], qb[p], pa[p], pb[p]) for p in parts]
    assert _same(split_checks.joined_checks(parts, checks), full)
    assert not _same(split_checks.joined_checks(parts[::-1], checks), full)


def _ranking_right(seeds: range, cores: int, monkeypatch) -> tuple[bool, int]:
    """Whether :func:`session_branch._ranked` finds the largest ``(key, -k)`` for random keys and bounds
    (ties and exact bounds included) on ``cores`` cores, and the branches it skipped (one core)."""
    monkeypatch.setattr(forked_calls, "available_cores", lambda: cores)
    right, skipped = True, 0
    for seed in seeds:
        rng = np.random.default_rng(seed)
        n = int(rng.integers(2, 9))
        keys = [(bool(rng.random() < 0.9), int(rng.integers(0, 5)), 5, float(rng.integers(0, 3))) for _ in range(n)]
        exact = rng.random(n) < 0.3
        bounds = [(k if e else (k[0], k[1] + int(rng.integers(0, 3)), k[2], k[3]), bool(e))
                  for k, e in zip(keys, exact, strict=True)]
        asked: list[int] = []
        got = session_branch._ranked(bounds, lambda k: asked.append(k) or keys[k])  # noqa: B023
        right &= got == max(range(n), key=lambda k: (keys[k], -k))
        skipped += n - len(asked)
    return right, skipped


def test_the_branch_ranking_is_the_same_on_one_core_and_two(monkeypatch):
    right, skipped = _ranking_right(range(30), 1, monkeypatch)
    assert right and skipped > 0  # the skip rule works, and picks the best
    assert _ranking_right(range(12), 2, monkeypatch)[0]  # forked: the best so far shared
    # a broken skip rule (the bound held against the best's flag and count alone, the count taken as
    # reached) picks worse branches
    monkeypatch.setattr(session_branch._Best, "beats", lambda self, bound: self._value[0] > -np.inf
                        and session_branch._floats(bound)[:1] <= self._floats_now()[:1])
    assert not _ranking_right(range(30), 1, monkeypatch)[0]


def _chain_args(setup, poses: int, pool: int):
    """``chain_design``'s arguments as ``optcal plan`` passes them, one design pose replaced by a pool pose
    infeasible on the branch the design is chained on (so a pose is swapped)."""
    caught = []

    class Caught(Exception):
        pass

    def keep(*a, **k):
        caught.append((a, k))
        raise Caught

    orig = plan_chaining.chain_design
    plan_chaining.chain_design = keep
    try:
        session_plan.plan_session(setup, poses, pool_size=pool, session=True)
    except Caught:
        pass
    finally:
        plan_chaining.chain_design = orig
    a, k = caught[0]
    q_pool, picked = a[1], np.array(a[4])
    arm = choose_branch(setup, session_settings_of(setup), q_pool[picked], np.arange(0))[0]
    bad = np.flatnonzero(pose_states(arm, q_pool)[2] != "ok")
    picked[3] = bad[~np.isin(bad, picked)][0]
    return (*a[:4], picked, *a[5:]), k


def _chained(a, k, cores: int, monkeypatch, split: int = 8) -> tuple[bytes, np.ndarray, int, int]:
    """``(the session's bytes, its pool rows, its poses, its swaps)`` chained on ``cores`` cores, the checks
    of ``split`` moves or more split (8: the move graph's 21 too, and the tour's checked and timed moves)."""
    monkeypatch.setattr(split_checks, "MIN_SPLIT", split)
    monkeypatch.setattr(split_checks, "MIN_TIMED", split)
    monkeypatch.setattr(forked_calls, "available_cores", lambda: cores)
    session, rows = chain_design(*a, **k)
    return _bytes(dataclasses.replace(session, check_seconds=0.0)), np.asarray(rows), session.n_poses, len(session.swaps)


@pytest.mark.parametrize("ahead", ["taken", "given up"])
def test_a_session_chained_on_two_cores_is_the_one_core_session(example, monkeypatch, pytestconfig, ahead):
    """Forked, the swaps found beside the graph taken; or found here (the graph not split) and given up
    (as where home moves): the one-core session either way, the chain not changed by what was given up."""
    setup, _ = example
    a, k = cached(pytestconfig, "test_split_checks.chain_args", lambda: _chain_args(setup, 6, 300))
    with monkeypatch.context() as m:  # kept between runs (a deterministic value: tests/fixture_cache.py)
        one = cached(pytestconfig, "test_split_checks.one_core", lambda: _chained(a, k, 1, m))
    taken = []
    take = session_chaining._take_swaps
    monkeypatch.setattr(session_chaining, "_take_swaps",
                        lambda *x: taken.append(take(*x) if ahead == "taken" else False) or taken[-1])
    two = _chained(a, k, 2, monkeypatch, 8 if ahead == "taken" else 1000)
    assert one[2] == 6 and one[3] >= 1 and taken == [ahead == "taken"]  # a pose swapped, found beside the graph
    assert np.array_equal(one[1], two[1])
    assert one[0] == two[0]  # every field, the motion's timed moves and waypoints too


def _bytes(session) -> bytes:
    """Every number of a session, walked depth first (dataclasses, arrays, tuples), the setup and the
    measurer models left out."""
    out, todo = [], [(session, 0)]
    while todo:
        v, depth = todo.pop()
        if isinstance(v, np.ndarray):
            out.append(v.dtype.str.encode() + (repr(v.tolist()).encode() if v.dtype == object else v.tobytes()))
        elif dataclasses.is_dataclass(v) and not isinstance(v, type) and depth < 4:
            names = [f.name for f in dataclasses.fields(v) if f.name not in ("setup", "arm", "session_arm")]
            todo += [(getattr(v, n), depth + 1) for n in reversed(names)]
        elif isinstance(v, (list, tuple)):
            out.append(b"[%d" % len(v))
            todo += [(x, depth + 1) for x in reversed(v)]
        else:
            out.append(b"<object>" if " at 0x" in repr(v) else repr(v).encode())
    return b"|".join(out)


@pytest.mark.parametrize("via_ok", [True, False])
@pytest.mark.parametrize("elbow_ok", [True, False])
def test_a_via_and_an_elbow_tried_at_once_are_tried_one_after_the_other(monkeypatch, via_ok, elbow_ok):
    """The repair's via-pose and other elbow angle tried on two cores (``ChainState.via_or_elbow``): the
    chain and the moves counted are those of trying them one after the other, whichever links."""

    def add_via(self, A, B):  # counts its checks whether it links or not, changes the chain where it links
        self.checked += 3 + A.size
        if via_ok:
            self.Q, self.D = self.Q + 1.0, self.D * 2.0
            self.vias.append(int(B[0]))
        return via_ok

    def other_elbow(self, node, reach):
        self.checked += 5 + node
        if elbow_ok:
            self.P = self.P.copy()
            self.P[node] += 0.5
        return elbow_ok

    monkeypatch.setattr(session_repair.ChainState, "add_via", add_via)
    monkeypatch.setattr(session_repair.ChainState, "other_elbow", other_elbow)
    got = []
    for cores in (1, 2):
        monkeypatch.setattr(forked_calls, "available_cores", lambda c=cores: c)
        state = session_repair.ChainState(None, np.zeros((4, 2)), np.zeros((4, 1, 2)), np.eye(2), [0, 1],
                                          np.zeros((3, 2)), np.zeros(3), np.ones((3, 3)), checked=10)
        ok = state.via_or_elbow(np.array([0, 1]), np.array([2]), True, 2, np.array([1]))
        got.append((ok, state.Q.tobytes(), state.P.tobytes(), state.D.tobytes(), state.vias, state.checked))
    assert got[0] == got[1] and got[0][0] == (via_ok or elbow_ok)


@pytest.mark.parametrize("via_ok", [True, False])
def test_an_elbow_that_fails_fails_as_one_after_the_other(monkeypatch, via_ok):
    """An error of the other elbow angle tried beside the via-pose is raised only where it is raised one
    after the other: where the via-pose does not link."""

    def add_via(self, A, B):
        self.checked += 1
        return via_ok

    def other_elbow(self, node, reach):
        raise ValueError("elbow")

    monkeypatch.setattr(session_repair.ChainState, "add_via", add_via)
    monkeypatch.setattr(session_repair.ChainState, "other_elbow", other_elbow)
    for cores in (1, 2):
        monkeypatch.setattr(forked_calls, "available_cores", lambda c=cores: c)
        state = session_repair.ChainState(None, np.zeros((4, 2)), np.zeros((4, 1, 2)), np.eye(2), [0, 1],
                                          np.zeros((3, 2)), np.zeros(3), np.ones((3, 3)))
        if via_ok:
            assert state.via_or_elbow(np.array([0]), np.array([2]), True, 2, np.array([1])) and state.checked == 1
        else:
            with pytest.raises(ValueError, match="elbow"):
                state.via_or_elbow(np.array([0]), np.array([2]), True, 2, np.array([1]))
