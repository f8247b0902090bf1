"""The adaptive session: next best poses at the current estimate, the stopping rule, resuming a plan."""

from __future__ import annotations

import numpy as np
import pytest

from optcal.app.next_job import next_poses
from optcal.errors import SetupError
from optcal.files.pose_set import PoseSet
from optcal.identification.design_information import design_information
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.design.greedy_design import greedy
from optcal.planners.plan.plan_design import design_problem
from optcal.planners.pool.feasible_pool import feasible_pool
from tests.helpers import leg_setup, random_poses


def _perfect(setup, n: int, seed: int) -> PoseSet:
    """Noise-free measurements of random poses on the nominal robot (x = 0 is the answer)."""
    q = random_poses(setup, n, seed).q_rad
    T = setup.base.T_nominal @ fk(setup.chain, q) @ setup.tool.T_nominal
    return PoseSet(setup.chain.joint_names, q, T, True, tuple(str(i + 1) for i in range(n)), "perfect")


def test_next_with_one_pose_from_a_perfect_nominal_is_the_static_greedy_step():
    setup = leg_setup()
    measured = _perfect(setup, 12, seed=1)
    job = next_poses(setup, measured, n_next=1, pool=1500, seed=4)
    np.testing.assert_allclose(job.calibration.x, 0.0, atol=1e-7)  # SI: the nominal is the answer
    # the static step: blocks at the nominal, the measured poses forced, the same pool
    pool = feasible_pool(setup, 1500, 4)
    info = design_information(design_problem(setup, np.vstack([measured.q_rad, pool.q_rad])))
    n = measured.n_poses
    picked = greedy(info.blocks, n + 1, F0=info.F0, forced=np.arange(n))
    np.testing.assert_array_equal(job.next.q_rad, pool.q_rad[[picked[-1] - n]])
    np.testing.assert_array_equal(job.next.q_measurer_rad, pool.q_measurer_rad[[picked[-1] - n]])
    assert set(job.files()) == {"next.csv", "next.json"}
    assert "no [session] target_std" in job.summary()


def _session(**target):
    return {"session": {"target_std": target}}


def test_loose_targets_stop_and_tight_targets_predict_a_count_that_meets_them():
    measured = _perfect(leg_setup(), 20, seed=2)
    loose = next_poses(leg_setup(**_session(offset_deg=10.0, base_mm=100.0)), measured, n_next=2, pool=1500)
    assert loose.next.stop and loose.next.more_needed == 0
    assert "stop: every target met" in loose.summary()
    now = loose.next.std_now
    worst = max(v for n, v in now.items() if n.startswith("offset."))
    tight = next_poses(leg_setup(**_session(offset_deg=0.6 * worst)), measured, n_next=2, pool=1500)
    nb = tight.next
    assert not nb.stop and nb.more_needed is not None and nb.more_needed >= 1
    assert f"about {nb.more_needed} more poses" in tight.summary()
    # the count is the first greedy prefix that meets the targets: one pose fewer does not
    from optcal.planners.scoring.next_best_poses import next_best_poses

    r = tight.calibration
    at = next_best_poses(tight.setup, r.problem, r.x, nb.more_needed, r.identifiability, pool_size=1500)
    assert all(at.std_after[n] <= t for n, t in nb.targets.items())
    if nb.more_needed > 1:
        before = next_best_poses(tight.setup, r.problem, r.x, nb.more_needed - 1, r.identifiability, pool_size=1500)
        assert any(before.std_after[n] > t for n, t in nb.targets.items())


def test_a_per_parameter_target_wins_over_its_group_and_the_cap_is_reported():
    measured = _perfect(leg_setup(), 20, seed=2)
    job = next_poses(leg_setup(**_session(offset_deg=10.0, **{"offset.q3": 1e-9})), measured, n_next=1, pool=300)
    assert job.next.targets["offset.q3"] == 1e-9 and job.next.targets["offset.q4"] == 10.0
    assert job.next.unmet == ("offset.q3",) and job.next.cap_hit
    assert "(the cap)" in job.summary()


@pytest.mark.parametrize(
    ("target", "words"),
    [
        ({"offset_rad": 0.1}, "unknown key 'offset_rad'"),
        ({"offset_deg": -1.0}, "target_std.offset_deg must be > 0"),
        ({"offset.q9": 0.1}, "names 'offset.q9', not a parameter"),
        ({"offset.q1": 0.01}, "target_std.offset.q1 cannot be reached: offset.q1 is held at its nominal by the datum rule"),
    ],
)
def test_bad_targets_name_the_key(target, words):
    measured = _perfect(leg_setup(), 12, seed=1)
    with pytest.raises(SetupError, match=words.replace("(", r"\(").replace(".", r"\.")):
        next_poses(leg_setup(**_session(**target)), measured, n_next=1, pool=300)


def test_keep_forces_the_kept_poses_into_the_design_and_plans_new_ones():
    from optcal.planners.plan.session_plan import plan_session

    setup = leg_setup()
    first = plan_session(setup, 10, pool_size=800, seed=3)
    kept = first.q_rad[:6]
    plan = plan_session(setup, 8, pool_size=800, seed=3, keep_q_rad=kept)
    assert plan.n_poses == 8 and plan.kept.n_poses == 6 and plan.kept.session_start is None
    # the new poses are not the kept ones (the same pool holds them: they are taken out)
    assert not np.any(np.all(np.abs(plan.q_rad[:, None] - kept[None]) < 1e-9, axis=2))
    # the design is kept + new: its stds and log det are those of the 14 poses together
    info = design_information(design_problem(setup, np.vstack([kept, plan.q_rad])))
    np.testing.assert_allclose(plan.plan.log_det, info.log_det(), rtol=1e-9)
    for name, v in info.predicted_std().items():
        np.testing.assert_allclose(plan.plan.predicted_std[name], v, rtol=1e-7)
    # the chosen new poses beat random new ones after the same kept poses (the baseline includes them too)
    random = next(b for b in plan.baselines if b.name == "random")
    assert plan.plan.log_det > random.log_det
    doc = plan.to_json()
    np.testing.assert_allclose(doc["kept"]["q_deg"], np.rad2deg(kept))


def test_keep_with_a_session_chains_the_new_poses_and_says_where_it_starts(tmp_path):
    from optcal.app.plan_job import plan

    setup = leg_setup()
    first = plan(setup, 10, pool=800, seed=3, session=False)
    kept = first.poses.q_rad[:5]
    job = plan(setup, 6, pool=800, seed=3, keep=PoseSet(setup.chain.joint_names, kept))
    s = job.planned
    assert s.kept.session_start in ("last kept pose", "home") and s.session is not None
    if s.kept.session_start == "last kept pose":
        np.testing.assert_allclose(s.session.home_rad, kept[-1])
    assert job.to_json()["kept"]["session_start"] == s.kept.session_start
    assert "kept 5 measured poses" in job.summary() and s.kept.session_start in job.summary()
    assert not np.any(np.all(np.abs(s.q_rad[:, None] - kept[None]) < 1e-9, axis=2))


def test_the_commands_write_next_csv_and_a_plan_with_kept_poses(tmp_path, capsys):
    import json

    from optcal.app.cli import main
    from optcal.files.measurement_file import read_poses
    from tests.helpers import EXAMPLE

    data = EXAMPLE.parent / "measurements.csv"
    rc = main(["next", "--setup", str(EXAMPLE), "--data", str(data), "--out", str(tmp_path / "n"), "--poses", "2",
               "--pool", "1000"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "std after" in out and "next.csv" in out
    listed = read_poses(tmp_path / "n" / "next.csv", ("q1", "q2", "q3", "q4", "q5", "q6"))
    assert listed.n_poses == 2 and all(f"a{k}" in listed.extra for k in range(1, 8))
    n_measured = read_poses(data, listed.joint_names).n_poses
    assert json.loads((tmp_path / "n" / "next.json").read_text())["n_measured"] == n_measured
    rc = main(["plan", "--setup", str(EXAMPLE), "--poses", "3", "--pool", "1000", "--no-session", "--keep",
               str(data), "--out", str(tmp_path / "p")])
    assert rc == 0
    assert json.loads((tmp_path / "p" / "plan.json").read_text())["kept"]["n_poses"] == n_measured
    rc = main(["next", "--setup", str(EXAMPLE), "--data", str(data), "--out", str(tmp_path / "m"), "--poses", "0"])
    assert rc == 2


def test_next_never_repeats_a_measured_pose_even_when_the_pool_holds_it():
    setup = leg_setup()
    pool = feasible_pool(setup, 1500, 0)
    q = pool.q_rad[:15]
    T = setup.base.T_nominal @ fk(setup.chain, q) @ setup.tool.T_nominal
    measured = PoseSet(setup.chain.joint_names, q, T, True, tuple(str(i + 1) for i in range(15)), "from the pool")
    nb = next_poses(setup, measured, n_next=20, pool=1500, seed=0).next
    assert nb.q_rad.shape == (20, 6)
    assert not np.any(np.all(np.abs(nb.q_rad[:, None] - q[None]) < 1e-9, axis=2))
    assert len({tuple(r) for r in nb.q_rad}) == 20
