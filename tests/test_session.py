"""Issue 13: a plan the lab can run (one continuous measurer branch, every move checked, timed, exported)."""

import csv
import dataclasses
import io
import itertools
import json
import re

import numpy as np
import pytest
import yaml

from optcal.app.cli import main
from optcal.errors import SetupError
from optcal.files.float_text import yaml_float
from optcal.files.measurement_file import parse_poses
from optcal.files.setup_file import read_setup_file
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.clearance.capsule_clearance import min_clearance, world_capsules
from optcal.planners.clearance.capsule_model import capsules_for
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.plan.session_plan import plan_session
from optcal.planners.pool.shared_workspace import contact_pairs
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.move_graph import move_times as _moves
from optcal.planners.session.session_arm import session_arm as _arm
from optcal.planners.session.session_check import check_session
from optcal.planners.session.session_export import leg_trajectory_yaml, measurements_template_csv, session_csv
from optcal.planners.session.session_order import session_order, shortest_moves, tour_time
from optcal.planners.session.session_settings import parse_session, session_settings_of
from optcal.planners.session.transition_check import check_transitions
from tests.fixture_cache import cached
from tests.helpers import YAML_LOADER
from tests.test_setup_file import EXAMPLE

pytestmark = pytest.mark.xdist_group("session")  # its module fixture built once (--dist loadgroup)


@pytest.fixture(scope="module")
def setup():
    return read_setup_file(EXAMPLE)


@pytest.fixture(scope="module")
def planned(setup, pytestconfig):
    """The issue's case: 30 poses on the example setup, chained into a session (kept between runs:
    tests/fixture_cache.py)."""
    return cached(pytestconfig, "test_session.planned", lambda: plan_session(setup, 30, session=True))


def _foot_flange(setup, q_leg):
    T_tcp_inv = np.linalg.inv(plan_settings(setup).T_flange_tcp)
    return setup.base.T_nominal @ fk(setup.chain, q_leg) @ setup.tool.T_nominal @ T_tcp_inv


def test_every_waypoint_reproduces_the_foot_pose(planned, setup):
    s = planned.session
    F_arm = fk(setup.measurer, s.waypoint_q_measurer_rad)
    F_leg = _foot_flange(setup, s.waypoint_q_rad)
    np.testing.assert_allclose(F_arm[:, :3, 3], F_leg[:, :3, 3], atol=1e-6)  # [m]
    np.testing.assert_allclose(F_arm[:, :3, :3], F_leg[:, :3, :3], atol=1e-6)
    # plan.csv's a1..a7 are the session's continuous solution at the poses
    np.testing.assert_allclose(planned.q_measurer_rad, s.q_measurer_rad, atol=0)
    np.testing.assert_allclose(
        fk(setup.measurer, planned.q_measurer_rad), _foot_flange(setup, planned.q_rad), atol=1e-6
    )


def test_consecutive_waypoints_differ_by_at_most_the_resolution(planned):
    s = planned.session
    q = np.concatenate([s.waypoint_q_rad, s.waypoint_q_measurer_rad], axis=1)
    step = np.abs(np.diff(q, axis=0)).max(axis=0)
    assert np.all(step <= s.resolution_rad * (1 + 1e-9)), np.rad2deg(step)
    assert np.rad2deg(s.resolution_rad) <= 1.0
    # one branch: the middle angle of each spherical group and the elbow never change sign
    for j in (1, 3, 5):
        signs = np.sign(s.waypoint_q_measurer_rad[:, j])
        assert np.all(signs == signs[0]), f"a{j + 1} changes sign"


def test_limits_and_clearance_hold_at_every_waypoint(planned, setup):
    s, plan = planned.session, plan_settings(setup)
    lo, hi = setup.measurer.lower_rad, setup.measurer.upper_rad
    qa, ql = s.waypoint_q_measurer_rad, s.waypoint_q_rad
    assert np.all(qa >= lo + plan.measurer_margin_rad - 1e-12) and np.all(
        qa <= hi - plan.measurer_margin_rad + 1e-12
    )
    assert np.all(ql >= setup.chain.lower_rad - 1e-12) and np.all(ql <= setup.chain.upper_rad + 1e-12)
    legc, armc = capsules_for(setup.chain.name), capsules_for(setup.measurer.name)
    d = min_clearance(
        world_capsules(legc, setup.chain, setup.base.T_nominal, ql),
        legc.radius_m,
        world_capsules(armc, setup.measurer, np.eye(4), qa),
        armc.radius_m,
        exclude=contact_pairs(legc, armc, setup.chain, setup.measurer),
    ).distance_m
    assert d.min() >= plan.clearance_m
    # the moves' least clearance is over the elbow band: at most the planned elbow's, above the floor
    assert plan.clearance_m <= s.move_min_clearance_m.min() <= d.min() * (1 + 1e-9)


def test_chaining_costs_at_most_half_a_percent_of_d_efficiency(planned):
    s = planned.session
    assert s.d_efficiency_cost <= 0.005, s.to_json()["swaps"]
    np.testing.assert_allclose(s.d_efficiency_session, planned.plan.d_efficiency, rtol=1e-9)
    assert planned.to_json()["session"]["D_efficiency_cost"] == s.d_efficiency_cost


def test_session_time_respects_the_speed_and_acceleration_limits_and_adds_the_dwell(planned, setup):
    s = planned.session
    st = session_settings_of(setup)
    n = setup.chain.n_joints
    q = np.concatenate([s.waypoint_q_rad, s.waypoint_q_measurer_rad], axis=1)
    dt, dq = np.diff(s.t_s), np.abs(np.diff(q, axis=0))
    moving = dq.max(axis=1) > 1e-12  # the dwell rows repeat the pose
    speed = dq[moving] / dt[moving, None]  # mean speed over each step: at most the peak
    assert np.all(speed <= st.usable_speed_rad_s * (1 + 1e-9))
    # the time law's own rates at the waypoints: within the limb's limits, at rest at every measurement
    assert np.all(np.abs(s.waypoint_qd_rad_s) <= st.usable_speed_rad_s[:n] * (1 + 1e-9))
    assert np.all(np.abs(s.waypoint_qdd_rad_s2) <= st.usable_acceleration_rad_s2[:n] * (1 + 1e-9))
    at = s.waypoint_measure > 0
    np.testing.assert_array_equal(s.waypoint_qd_rad_s[at], 0.0)
    np.testing.assert_array_equal(s.waypoint_qdd_rad_s2[at], 0.0)
    # slower than the speed-only model (acceleration phases), not by more than half
    assert s.move_time_s.sum() > s.move_speed_only_s.sum()
    assert s.move_time_s.sum() < 1.5 * s.move_speed_only_s.sum()
    np.testing.assert_allclose(s.total_time_s, s.move_time_s.sum() + s.n_poses * st.dwell_s, rtol=1e-12)
    measured = s.waypoint_measure[s.waypoint_measure > 0]
    assert sorted(measured.tolist()) == list(range(1, s.n_poses + 1))
    np.testing.assert_allclose(s.waypoint_q_rad[s.waypoint_measure > 0], s.q_rad[measured - 1], atol=1e-12)
    np.testing.assert_allclose(s.waypoint_q_rad[[0, -1]], [s.home_rad, s.home_rad], atol=1e-12)


def test_the_checker_agrees_with_dense_sampling_of_each_move(planned, setup):
    """Verdicts at <= 1 deg against an independent 0.1 deg sampling of the same paths."""
    st = session_settings_of(setup)
    s = planned.session
    arm = _arm(setup, st, s.branch)
    q = s.q_rad[:10]
    psi, _, why = pose_states(arm, q)
    assert np.all(why == "ok")
    i, j = np.triu_indices(q.shape[0], 1)
    v = check_transitions(arm, q[i], q[j], psi[i], psi[j])
    assert 0 < v.ok.sum() < v.ok.size  # both verdicts occur
    fine = dataclasses.replace(_arm(setup, st, s.branch), resolution_rad=np.deg2rad(0.1), band_rad=0.0)
    from optcal.planners.reachability.ik_vectors import wrap_angle as _wrap

    for t in range(i.size):
        sgrid = np.linspace(0, 1, 2001)
        ql = q[i[t]] + sgrid[:, None] * (q[j[t]] - q[i[t]])
        p = psi[i[t]] + sgrid * _wrap(psi[j[t]] - psi[i[t]]) + v.bend_rad[t] * np.sin(np.pi * sgrid)
        qa = fine.solve(ql, p)
        _, _, reason = fine.evaluate(ql, qa)
        jump = np.abs(np.diff(qa, axis=0)).max(axis=1) > np.deg2rad(1.0)
        dense_ok = bool(np.all(reason == "ok") and not jump.any())
        if v.ok[t]:  # a feasible verdict must hold on the dense grid
            assert dense_ok, (i[t], j[t], set(reason))


def test_order_search_finds_the_brute_force_optimum_on_small_tours():
    rng = np.random.default_rng(0)
    for _ in range(15):
        k = 6
        P = rng.uniform(0, 1, (k + 1, 2))
        D = np.linalg.norm(P[:, None] - P[None], axis=2)
        cut = np.triu(rng.uniform(size=D.shape) < 0.3, 1)
        D[cut | cut.T] = np.inf
        got = session_order(D)
        best = min(tour_time(D, list(p)) for p in itertools.permutations(range(k)))
        np.testing.assert_allclose(got.move_time_s, best, rtol=1e-9)
        np.testing.assert_allclose(tour_time(D, got.order), got.move_time_s, rtol=1e-12)


def test_an_infeasible_move_passes_a_via_pose():
    D = np.array([[0, 1, 1, 9], [1, 0, np.inf, 1], [1, np.inf, 0, np.inf], [9, 1, np.inf, 0]], float)
    E, _ = shortest_moves(D)
    assert E[1, 2] == 2.0  # 1 -> home -> 2
    tour = session_order(D, n_required=3)  # node 3 is an optional via-pose
    assert tour.feasible and sorted(tour.order.tolist()) == [0, 1]
    assert tour.move_time_s == 1 + 2 + 1  # home -> 1 -> (home) -> 2 -> home, or reversed
    assert any(len(p) > 2 for p in tour.paths)


def test_session_files_are_consistent(planned, setup):
    s = planned.session
    rows = list(csv.DictReader(io.StringIO(session_csv(s))))
    assert list(rows[0]) == ["t_s", *setup.chain.joint_names, *setup.measurer.joint_names, "measure"]
    assert len(rows) == s.t_s.size
    ids = [int(r["measure"]) for r in rows if r["measure"]]
    assert ids == list(range(1, s.n_poses + 1))
    doc = yaml.load(leg_trajectory_yaml(s), Loader=YAML_LOADER)  # libyaml, as the controller parser reads it
    assert doc["joint_names"] == list(setup.chain.joint_names)
    t = np.array(
        [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in doc["points"]]
    )
    assert np.all(np.diff(t) > 0)
    pos = np.array([p["positions"] for p in doc["points"]])
    np.testing.assert_allclose(pos[0], s.home_rad, atol=1e-12)
    np.testing.assert_allclose(t[-1], s.total_time_s, atol=1e-8)
    template = list(csv.DictReader(io.StringIO(measurements_template_csv(s))))
    assert [r["pose"] for r in template] == [str(i + 1) for i in range(s.n_poses)]
    assert all(r[c] == "" for r in template for c in "xyzabc")
    filled = re.sub(r",,,,,,$", ",0,0,0,0,0,0", measurements_template_csv(s), flags=re.M)
    np.testing.assert_allclose(parse_poses(filled, setup.chain.joint_names).q_rad, s.q_rad, atol=1e-12)
    j = planned.to_json()["session"]
    assert len(j["transitions"]) == s.n_poses + 1
    assert set(j["measurer_start_deg"]) == set(setup.measurer.joint_names)
    assert {"x", "y", "z", "a", "b", "c"} <= set(j["bolt_at"])


def _plain_session_csv(s):
    """session.csv written a value at a time through csv.writer (what session_csv replaces)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["t_s", *s.limb_joint_names, *s.measurer_joint_names, "measure"])
    q, a = np.rad2deg(s.waypoint_q_rad), np.rad2deg(s.waypoint_q_measurer_rad)
    load = s.waypoint_load if s.waypoint_load is not None else np.zeros(s.t_s.size, int)
    for i, (m, lo) in enumerate(zip(s.waypoint_measure, load, strict=True)):
        label = "" if m == 0 else s.labels[m - 1] if lo == 0 else f"{s.labels[m - 1]}.{lo}"
        w.writerow([repr(float(s.t_s[i])), *(repr(float(v)) for v in q[i]), *(repr(float(v)) for v in a[i]), label])
    return out.getvalue()


def _plain_yaml_points(s):
    """leg_trajectory.yaml's points written a value at a time."""
    lines = []
    for i in np.flatnonzero(np.concatenate([[True], np.diff(np.round(s.t_s * 1e9)) > 0])):
        for key, v in (("  - positions", s.waypoint_q_rad), ("    velocities", s.waypoint_qd_rad_s),
                       ("    accelerations", s.waypoint_qdd_rad_s2)):
            lines.append(f"{key}: [" + ", ".join(yaml_float(x) for x in v[i]) + "]")
        sec = int(np.floor(float(s.t_s[i])))
        nsec = round((float(s.t_s[i]) - sec) * 1e9)
        sec, nsec = (sec + 1, nsec - 1_000_000_000) if nsec >= 1_000_000_000 else (sec, nsec)
        lines.append(f"    time_from_start: {{sec: {sec}, nanosec: {nsec}}}")
    return "\n".join(lines) + "\n"


def test_session_files_are_the_plain_writing_of_every_value(planned):
    """The files written a column at a time (each distinct float formatted once, rows joined) are,
    byte for byte, those written value by value through csv.writer, labels that need quoting too."""
    s = planned.session
    labels = tuple(f'pose "{i}", left' if i % 2 else f"p{i}" for i in range(s.n_poses))
    for session in (s, dataclasses.replace(s, pose_labels=labels)):
        assert session_csv(session) == _plain_session_csv(session)
    assert leg_trajectory_yaml(s).split("points:\n")[1] == _plain_yaml_points(s)


def test_leg_trajectory_reads_as_floats_in_yaml_1_1(planned):
    """ROS 2's Python tools parse a message's YAML with PyYAML (YAML 1.1), which reads ``1e-05`` as a
    string: a rate that small (here forced onto one point) is written with a point, and every number of the
    file reads back as the float it is."""
    s = planned.session
    qd = s.waypoint_qd_rad_s.copy()
    moving = int(np.flatnonzero(np.abs(qd).max(axis=1) > 0)[0])
    qd[moving, 0], qd[moving, 1] = 1e-05, -2e-07
    # libyaml's parser, PyYAML's YAML 1.1 resolver (the pure-Python SafeLoader's, which reads 1e-05 as a string
    # too: the same types, 6x faster on the 5000 points)
    doc = yaml.load(leg_trajectory_yaml(dataclasses.replace(s, waypoint_qd_rad_s=qd)), Loader=yaml.CSafeLoader)
    assert yaml.load("1e-05", Loader=yaml.CSafeLoader) == yaml.safe_load("1e-05") == "1e-05"
    numbers = [v for p in doc["points"] for key in ("positions", "velocities", "accelerations") for v in p[key]]
    assert all(isinstance(v, float) for v in numbers)
    assert 1e-05 in numbers and -2e-07 in numbers


def test_check_names_the_first_infeasible_move(planned, setup, tmp_path, capsys):
    s = planned.session
    names = list(setup.chain.joint_names)
    good = tmp_path / "good.csv"
    good.write_text(
        ",".join(names)
        + "\n"
        + "\n".join(",".join(repr(float(v)) for v in np.rad2deg(q)) for q in s.q_rad)
        + "\n"
    )
    home = ", ".join(f"{n} = {float(v)!r}" for n, v in zip(names, np.rad2deg(s.home_rad), strict=True))
    with_home = _setup_with(tmp_path, f"[plan]\nhome_deg = {{ {home} }}")
    if s.move_n_via.sum() == 0:  # the planned order, re-checked as a hand-made list, passes
        assert (
            main(["plan", "--setup", str(with_home), "--check", str(good), "--out", str(tmp_path / "c")]) == 0
        )
        assert (tmp_path / "c" / "session.csv").exists()
    checked = check_session(read_setup_file(with_home), s.q_rad[:3], reorder=True)
    np.testing.assert_allclose(checked.home_rad, s.home_rad, atol=1e-9)
    # a pair no move links, as the checker sees it
    arm = _arm(setup, session_settings_of(setup), s.branch)
    psi, _, _ = pose_states(arm, s.q_rad)
    D, _ = _moves(arm, s.q_rad, psi)
    bad = tmp_path / "bad.csv"
    capsys.readouterr()
    for a, b in np.argwhere(~np.isfinite(D))[:20]:  # the check picks its own branch: some pair fails on all
        rows = "\n".join(",".join(repr(float(v)) for v in np.rad2deg(s.q_rad[k])) for k in (a, b))
        bad.write_text(",".join(names) + "\n" + rows + "\n")
        if main(["plan", "--setup", str(EXAMPLE), "--check", str(bad)]) == 2:
            break
    else:
        pytest.fail("no infeasible pair found")
    err = capsys.readouterr().err
    assert "move pose '2' -> pose '3'" in err and "nearest fix" in err, err  # the rows' labels: their file lines


def _setup_with(tmp_path, extra: str):
    p = tmp_path / "s.toml"
    p.write_text(EXAMPLE.read_text() + "\n" + extra + "\n")
    return p


@pytest.mark.parametrize(
    "extra, words",
    [
        ("[session]\nspeed_deg_s = { q4 = 0 }", "speed_deg_s.q4 must be > 0"),
        ("[session]\nspeed_deg_s = { a2 = -5 }", "speed_deg_s.a2 must be > 0"),
        ("[session]\nspeed_fraction = 1.5", "speed_fraction must be > 0 and <= 1"),
        ("[session]\ndwell_s = -1", "dwell_s must be >= 0"),
        ("[session]\nspeed = 3", "unknown key 'speed' in [session]"),
        ("[session]\nspeed_deg_s = { q9 = 3 }", "unknown joint 'q9'"),
        ("[plan]\nhome_deg = { q3 = -100 }", "home_deg.q3 = -100 is outside the joint limits"),
    ],
)
def test_bad_session_input_exits_2_naming_the_fix(tmp_path, capsys, extra, words):
    good = tmp_path / "one.csv"
    good.write_text("q1,q2,q3,q4,q5,q6\n0,0,0,30,0,0\n")
    assert main(["plan", "--setup", str(_setup_with(tmp_path, extra)), "--check", str(good)]) == 2
    assert words in capsys.readouterr().err


def test_session_settings_defaults_and_model_speeds(setup):
    st = parse_session(None, setup.chain, setup.measurer)
    np.testing.assert_allclose(np.rad2deg(st.measurer_speed_rad_s), [85, 85, 100, 75, 130, 135, 135])
    np.testing.assert_allclose(np.rad2deg(st.limb_speed_rad_s), 60.0)
    assert (st.speed_fraction, st.dwell_s) == (0.2, 5.0)
    st = parse_session(
        {"speed_deg_s": {"q4": 30, "a7": 50}, "speed_fraction": 0.5}, setup.chain, setup.measurer
    )
    assert np.rad2deg(st.limb_speed_rad_s[3]) == pytest.approx(30) and np.rad2deg(
        st.measurer_speed_rad_s[6]
    ) == pytest.approx(50)
    np.testing.assert_allclose(st.usable_speed_rad_s[3], 0.5 * np.deg2rad(30))
    from dataclasses import replace

    unnamed = replace(setup.measurer, name="my-arm")
    with pytest.raises(SetupError, match="speed_deg_s = "):
        parse_session(None, setup.chain, unnamed)


def test_plan_json_and_files_from_the_cli(tmp_path):
    out = tmp_path / "p"
    assert main(["plan", "--setup", str(EXAMPLE), "--poses", "6", "--pool", "600", "--out", str(out)]) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert doc["session"]["total_time_s"] > 6 * 5.0
    for name in ("session.csv", "leg_trajectory.yaml", "measurements_template.csv"):
        assert (out / name).stat().st_size > 0


@pytest.mark.slow
def test_the_arm_example_chains_a_shorter_session_and_states_its_cost(tmp_path, capsys):
    """The 6R arm example: its long joint-space moves between poses at its limits leave the iiwa's
    workspace for most pairs; bolted in the largest linked group, the chainer measures most of the
    poses: exit 0, a warning with the poses left out and the D-efficiency lost (issue 24, item 5)."""
    arm = str(EXAMPLE.parent / "arm_setup.toml")
    assert main(["plan", "--setup", arm, "--poses", "24", "--pool", "5000", "--out", str(tmp_path / "p")]) == 0
    err = capsys.readouterr().err
    assert re.search(r"the session measures (\d+) of the 24 planned poses: \d+ left out .*D-efficiency [\d.]+ % -> "
                     r"[\d.]+ %", err), err
    session = json.loads((tmp_path / "p" / "plan.json").read_text())["session"]
    assert 12 < session["D_efficiency_session"] * 100 < session["D_efficiency_selected"] * 100
    assert len(session["dropped"]) == 24 - len(session["pose_elbow"]) > 0
