"""Issue 24: ``plan --check`` by labels, limits named, every move listed, a feasible order proposed and
written, the ``measure`` column read, flags it would ignore refused, and every plan's plan.csv passing."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from optcal.app.cli import main
from optcal.app.plan_job import plan
from optcal.planners.session.runnable_session import SessionError
from optcal.planners.session.session_check import check_session
from optcal.planners.session.session_export import session_pose_list_csv
from tests.fixture_cache import cached
from tests.helpers import EXAMPLE, YAML_LOADER, leg_setup

pytestmark = pytest.mark.xdist_group("session_check")  # its module fixture built once (--dist loadgroup)

NAMES = ["q1", "q2", "q3", "q4", "q5", "q6"]


@pytest.fixture(scope="module")
def planned(tmp_path_factory, pytestconfig):
    out = tmp_path_factory.mktemp("checked")
    job = cached(pytestconfig, "test_session_check.planned", lambda: plan(EXAMPLE, 8, pool=600, seed=5))
    job.write(out)
    return job, out


def _list(path, rows, labels, arm_rows=None):
    """A pose list (label, the limb's joints [deg], and the iiwa's a1..a7 [deg] when given) written to ``path``."""
    arm = [] if arm_rows is None else [f"a{k}" for k in range(1, 8)]
    lines = [",".join(["pose", *NAMES, *arm])]
    for k, (label, q) in enumerate(zip(labels, rows, strict=True)):
        cells = [label, *(repr(float(v)) for v in q)]
        cells += [] if arm_rows is None else [repr(float(v)) for v in arm_rows[k]]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def _graph(job):
    """The plan's move graph over its poses (node i = pose i + 1, node 0 = home), on its own branch."""
    from optcal.planners.session.move_graph import move_times

    s = job.planned.session
    nodes = np.vstack([s.home_rad[None], s.q_rad])
    psi = np.concatenate([[s.pose_elbow_rad[0]], s.pose_elbow_rad])
    return move_times(s.motion.session_arm, nodes, psi)[0]


def test_the_plan_csv_of_a_plan_passes_its_check(planned, capsys):
    job, out = planned
    capsys.readouterr()
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(out / "plan.csv"), "--out", str(out / "c")]) == 0
    s = job.planned.session
    assert f"{s.n_poses} poses" in capsys.readouterr().out
    rows = list(csv.DictReader(io.StringIO((out / "c" / "session.csv").read_text())))
    assert [r["measure"] for r in rows if r["measure"]] == list(s.labels)  # the plan's labels, its order


def test_a_pose_outside_the_limbs_limits_is_named_as_such(planned, tmp_path):
    job, _ = planned
    q = np.rad2deg(job.planned.q_rad[:3]).copy()
    q[1, 3] = 125.0  # q4 limits [0, 120]
    q[2, 0] = -31.0
    with pytest.raises(SessionError) as err:
        check_session(job.planned.setup, np.deg2rad(q), labels=["a", "b", "c"])
    words = str(err.value)
    assert "pose 'b': q4 = 125 deg is outside the limb's limits [0, 120] deg" in words
    assert "pose 'c': q1 = -31 deg is outside the limb's limits [-30, 30] deg" in words
    assert "out of reach" not in words


def test_every_move_nothing_links_is_listed_by_label(planned, tmp_path, capsys):
    job, _ = planned
    s = job.planned.session
    D = _graph(job)[1:, 1:]
    found = [(a, b, c) for b in range(s.n_poses) for a in range(s.n_poses) for c in range(s.n_poses)
             if len({a, b, c}) == 3 and np.isinf(D[a, b]) and np.isinf(D[b, c]) and np.isfinite(D[a, c])]
    if not found:
        pytest.skip("every pose of this plan links to the others")
    a, b, c = found[0]
    rows = [a, b, c]
    path = _list(tmp_path / "bad.csv", np.rad2deg(s.q_rad[rows]), ["A", "B", "C"], np.rad2deg(s.q_measurer_rad[rows]))
    capsys.readouterr()
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "2 problem(s)" in err and "move pose 'A' -> pose 'B'" in err and "move pose 'B' -> pose 'C'" in err, err
    assert "no order of these poses is runnable: drop or replace pose 'B'" in err, err


def test_an_order_that_passes_other_poses_is_runnable_and_reorder_writes_a_quicker_one(planned, tmp_path, capsys):
    job, _ = planned
    s = job.planned.session
    D = _graph(job)[1:, 1:]
    order, left = [0], set(range(1, s.n_poses))
    while left:  # each next pose one the last cannot reach directly, where there is one
        cut = [j for j in sorted(left) if np.isinf(D[order[-1], j])]
        order.append((cut or sorted(left))[0])
        left.remove(order[-1])
    path = _list(tmp_path / "slow.csv", np.rad2deg(s.q_rad[order]), [f"L{i}" for i in order],
                 np.rad2deg(s.q_measurer_rad[order]))
    capsys.readouterr()
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(path)]) == 0
    out = capsys.readouterr().out
    if "pass other poses on the way" not in out:
        pytest.skip("every move of this order is direct")
    assert "of least time" in out and "--reorder writes it" in out
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(path), "--reorder", "--out", str(tmp_path / "r")]) == 0
    assert "warning:" in capsys.readouterr().err
    again = tmp_path / "r" / "reordered.csv"
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(again)]) == 0
    labels = [r["pose"] for r in csv.DictReader(io.StringIO(again.read_text())) if r.get("measure", "1") == "1"]
    assert sorted(labels) == sorted(f"L{i}" for i in order)


def test_via_rows_are_passed_not_measured(planned, tmp_path):
    job, _ = planned
    s = job.planned.session
    text = session_pose_list_csv(s, job.planned.setup)
    rows = list(csv.DictReader(io.StringIO(text)))
    # mark the third pose a via-pose: it is passed, not measured
    head = list(rows[0])
    if "measure" not in head:
        head.append("measure")
        for r in rows:
            r["measure"] = "1"
    rows[2]["measure"] = "0"
    (tmp_path / "vias.csv").write_text(",".join(head) + "\n" + "\n".join(",".join(r[c] for c in head) for r in rows))
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(tmp_path / "vias.csv"), "--out",
                 str(tmp_path / "v")]) == 0
    measured = [r["measure"] for r in csv.DictReader(io.StringIO((tmp_path / "v" / "session.csv").read_text()))
                if r["measure"]]
    assert rows[2]["pose"] not in measured and len(measured) == len(rows) - 1 - (rows[0]["pose"] == "home")


@pytest.mark.parametrize(
    "flags",
    [["--poses", "5"], ["--keep", "x.csv"], ["--pool", "100"], ["--seed", "3"], ["--no-session"], ["--report"],
     ["--criterion", "A"]],
)
def test_check_refuses_flags_it_would_ignore(flags, capsys):
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(EXAMPLE.parent / "plan.csv"), *flags]) == 2
    assert "would be ignored by --check" in capsys.readouterr().err


def test_reorder_goes_with_check(capsys):
    assert main(["plan", "--setup", str(EXAMPLE), "--poses", "3", "--out", "/tmp/never", "--reorder"]) == 2
    assert "--reorder goes with --check" in capsys.readouterr().err


def test_a_bad_measure_cell_names_the_pose(tmp_path, capsys):
    p = tmp_path / "m.csv"
    p.write_text("pose,q1,q2,q3,q4,q5,q6,measure\nA,0,0,0,30,0,0,yes\n")
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(p)]) == 2
    assert "pose 'A' has measure = 'yes'" in capsys.readouterr().err


def test_min_separation_keeps_planned_poses_apart():
    from optcal.planners.plan.session_plan import plan_session

    apart = plan_session(leg_setup(), 14, pool_size=700, seed=3)
    d = np.abs(apart.q_rad[:, None] - apart.q_rad[None]).max(axis=2)
    np.fill_diagonal(d, np.inf)
    assert np.rad2deg(d.min()) >= 2.0 - 1e-9
    close = plan_session(leg_setup(plan={"min_separation_deg": 0.0}), 14, pool_size=700, seed=3)
    assert close.separation_swaps == 0 and close.plan.log_det >= apart.plan.log_det - 1e-9


def test_separate_poses_on_a_pool_of_near_copies():
    from optcal.planners.plan.pose_separation import closest_pair, separate_poses

    rng = np.random.default_rng(0)
    base = rng.uniform(-1, 1, (30, 3))
    pool = np.vstack([base, base + 1e-3])  # every candidate has a copy 0.06 deg away
    blocks = rng.normal(size=(60, 2, 4))
    design = np.array([0, 30, 1, 31, 2, 32])  # three pairs of copies
    out, swaps = separate_poses(pool, blocks, np.eye(4) * 1e-3, design, np.deg2rad(2.0))
    assert swaps == 3 and closest_pair(pool[out])[2] >= np.deg2rad(2.0)


def test_without_home_deg_the_start_is_the_first_pose_named_as_such_and_timed_once(planned, tmp_path, capsys):
    """No [plan] home_deg: the session starts and ends at the list's first measured pose. A message names
    that pose (never a home the user did not set), and the trajectory has one point per instant."""
    import yaml

    job, _ = planned
    q = np.rad2deg(job.planned.q_rad[:4])
    far = [8.2, -11.5, -85.1, 2.0, 28.2, 20.6]  # out of the iiwa's reach on every branch here
    bad = _list(tmp_path / "bad.csv", np.vstack([far, q]), ["w", "x", "y", "z", "v"])
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "pose 'w', the list's first measured pose, where the session starts" in err and "home pose" not in err
    good = _list(tmp_path / "good.csv", q, ["x", "y", "z", "v"])
    assert main(["plan", "--setup", str(EXAMPLE), "--check", str(good), "--out", str(tmp_path / "c")]) == 0
    points = yaml.load((tmp_path / "c" / "leg_trajectory.yaml").read_text(), Loader=YAML_LOADER)["points"]
    t = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)  # a controller refuses two points at one instant
    np.testing.assert_allclose(points[0]["positions"], np.deg2rad(q[0]), atol=1e-12)
