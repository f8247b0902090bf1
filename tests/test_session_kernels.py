"""The session check's per-waypoint kernels made cheaper (issue 28f), held against the plain computation.

- :func:`~optcal.planners.reachability.ik_vectors.cross` against ``np.cross``, bit for bit (the IK's
  frames are built with it);
- :meth:`SessionArm.limit_reasons` (reasons as codes, named once) against the reasons assigned one
  by one, in the override order, on waypoints failing every way;

and a deliberately broken version of each fails the same comparison.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from optcal.files.setup_file import read_setup_file
from optcal.planners.reachability import ik_vectors
from optcal.planners.session import session_arm
from optcal.planners.session.session_arm import BRANCH_JOINTS
from optcal.planners.session.session_arm import session_arm as make_arm
from optcal.planners.session.session_settings import session_settings_of

ROOT = Path(__file__).resolve().parents[1]


def test_the_written_out_cross_product_is_numpys_bit_for_bit():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(500, 3)) * 10.0 ** rng.integers(-8, 8, (500, 1)), rng.normal(size=(500, 3))
    for x, y in ((a, b), (a[0], b), (a, b[0]), (a[:, None], b[None, :7])):
        assert ik_vectors.cross(x, y).tobytes() == np.cross(x, y).tobytes()
    swapped = np.cross(b, a)  # the other order: the same magnitudes, other signs (a broken cross)
    assert swapped.tobytes() != ik_vectors.cross(a, b).tobytes()


def _plain_reasons(arm, q_leg, q_arm):
    """The reasons as assigned one by one before issue 28f."""
    plan, leg, meas = arm.bodies[0], arm.setup.chain, arm.setup.planning_measurer()
    tol = 1e-12
    solved = np.all(np.isfinite(q_arm), axis=1)
    with np.errstate(invalid="ignore"):
        margin = np.min(np.minimum(q_arm - meas.lower_rad, meas.upper_rad - q_arm), axis=1)
    reason = np.full(q_leg.shape[0], "ok", dtype=object)
    reason[np.any((q_leg < leg.lower_rad - tol) | (q_leg > leg.upper_rad + tol), axis=1)] = "leg joint limits"
    with np.errstate(invalid="ignore"):
        reason[np.min(np.abs(q_arm[:, BRANCH_JOINTS]), axis=1) < plan.branch_margin_rad - tol] = "branch margin"
    reason[np.where(solved, margin, -np.inf) < plan.measurer_margin_rad - tol] = "joint limits"
    reason[~solved] = "out of reach"
    return reason


@pytest.fixture(scope="module")
def arm():
    setup = read_setup_file(ROOT / "examples" / "setup.toml")
    return make_arm(setup, session_settings_of(setup), 0)


def _waypoints(arm, n=4000):
    """Waypoints failing every way and every combination of ways (and passing)."""
    rng = np.random.default_rng(11)
    leg, meas = arm.setup.chain, arm.setup.planning_measurer()
    q_leg = rng.uniform(leg.lower_rad - 0.05, leg.upper_rad + 0.05, (n, leg.n_joints))
    q_arm = rng.uniform(meas.lower_rad - 0.05, meas.upper_rad + 0.05, (n, 7))
    q_arm[rng.random(n) < 0.2, 3] = rng.normal(scale=0.02, size=1)  # near a branch change
    q_arm[rng.random(n) < 0.1] = np.nan  # out of reach
    return q_leg, q_arm


def test_limit_reasons_as_codes_are_the_reasons_assigned_in_order(arm, monkeypatch):
    q_leg, q_arm = _waypoints(arm)
    margin, reason = arm.limit_reasons(q_leg, q_arm)
    plain = _plain_reasons(arm, q_leg, q_arm)
    assert reason.dtype == object and list(reason) == list(plain)
    assert set(plain) == set(session_arm.LIMIT_REASONS)  # every reason, so the order is tested
    reason[0] = "changed"  # the caller's own array (the check writes clearance reasons into it)
    assert arm.limit_reasons(q_leg, q_arm)[1][0] == plain[0]
    # the reasons named in another override order fail the comparison
    monkeypatch.setattr(session_arm, "LIMIT_REASONS", session_arm.LIMIT_REASONS[[0, 1, 3, 2, 4]])
    assert list(arm.limit_reasons(q_leg, q_arm)[1]) != list(plain)
    assert np.isfinite(margin).sum() > 0


def test_built_in_capsules_are_read_once_and_are_the_file_s(monkeypatch):
    from optcal.planners.clearance import capsule_model

    for name in ("ar601m-leg", "iiwa14"):
        kept, fresh = capsule_model.capsules_for(name), capsule_model._read_built_in(name)
        assert capsule_model.capsules_for(name) is kept and kept.links == fresh.links
        assert all(np.array_equal(getattr(kept, f), getattr(fresh, f)) for f in ("a_m", "b_m", "radius_m"))
        with pytest.raises(ValueError):
            kept.radius_m[0] = 1.0  # shared: read-only
    reads = []
    monkeypatch.setattr(capsule_model, "_BUILT_IN", {})
    monkeypatch.setattr(capsule_model, "_read_built_in", lambda name: reads.append(name))
    assert capsule_model.capsules_for("x") is None and capsule_model.capsules_for("x") is None and reads == ["x"]
