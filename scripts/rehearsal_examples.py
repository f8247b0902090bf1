"""Write the rehearsal's example plan folders (committed; rerun it when the session files' format changes).

- ``examples/through_iiwa/``: a hand-made session on ``examples/setup.toml`` whose move
  pose 1 -> pose 2 passes the leg's ankle through the iiwa's forearm, with the iiwa
  following on its branch (its elbow angle interpolated between the two poses, the
  planner's own choice at each); ``optcal plan --check examples/through_iiwa/poses.csv``
  refuses that move, ``optcal rehearse --unchecked`` shows the contact.
- ``tests/data/rehearsal_session/``: a short session (from pose 8 of ``examples/plan.csv`` to poses 9 and 22 and back,
  checked by the planner, at 40 % of the speed limits, 1.2 s dwells, still: zero speed at both points of
  each dwell) for the tests.

Usage: ``.venv/bin/python scripts/rehearsal_examples.py``
"""

from __future__ import annotations

import itertools
import tomllib
from pathlib import Path

import numpy as np
import yaml

from optcal.app.setup_loading import load_setup, parse_setup
from optcal.files.measurement_file import read_poses, write_pose_list_text
from optcal.planners.reachability.spherical_arm_ik import SphericalArm
from optcal.planners.session.runnable_session import RunnableSession
from optcal.planners.session.session_chaining import check_session, session_settings_of
from optcal.planners.session.session_export import session_files
from optcal.planners.session.transition_check import SessionArm, pose_states

ROOT = Path(__file__).resolve().parents[1]
THROUGH_DEG = (
    [-12.88, 22.47, -59.51, 119.59, 43.89, -14.55],
    [21.83, 4.69, -66.98, 119.59, 43.63, 18.47],
)  # found by a search: the straight path between them runs the ankle into iiwa_link_4
THROUGH_BRANCH = 1
SETTLE_S = 0.5  # the session stands this long at home before the first measurement
THROUGH_DWELL_S = 1.0  # short dwells: the example is rehearsed by the tests


def _session(names, q_leg, q_arm, t, measure) -> RunnableSession:
    """A RunnableSession holding only what the session files need (the waypoints)."""
    n0 = np.zeros(0)
    return RunnableSession(
        limb_joint_names=names[0], measurer_joint_names=names[1], branch=THROUGH_BRANCH, home_rad=q_leg[0],
        measurer_start_rad=q_arm[0], T_world_tool_home=np.eye(4), q_rad=q_leg[measure > 0],
        q_measurer_rad=q_arm[measure > 0], move_from=n0, move_to=n0, move_time_s=n0, move_min_clearance_m=n0,
        move_min_margin_rad=n0, move_n_via=n0, t_s=t, waypoint_q_rad=q_leg, waypoint_q_measurer_rad=q_arm,
        waypoint_measure=measure, dwell_s=0.0, speed_fraction=0.0, resolution_rad=0.0,
    )  # fmt: skip


def through_iiwa() -> None:
    """``examples/through_iiwa/``: home = pose 1, pose 1 -> pose 2 through the iiwa, back home the same way."""
    setup = load_setup(ROOT / "examples" / "setup.toml")
    settings = session_settings_of(setup)
    arm = SessionArm(
        setup, SphericalArm.from_chain(setup.measurer), THROUGH_BRANCH, settings.resolution_rad, settings.usable_speed_rad_s
    )
    A, C = (np.deg2rad(q) for q in THROUGH_DEG)
    psi, _, why = pose_states(arm, np.stack([A, C]))
    assert (why == "ok").all(), why
    m = int(np.ceil(np.abs(C - A).max() / settings.resolution_rad)) + 1
    s = np.linspace(0.0, 1.0, m)
    q_leg = A + s[:, None] * (C - A)
    dpsi = (psi[1] - psi[0] + np.pi) % (2 * np.pi) - np.pi
    q_arm = arm.solve(q_leg, psi[0] + s * dpsi)
    step = np.abs(np.diff(np.concatenate([q_leg, q_arm], axis=1), axis=0))
    dt = (step / settings.usable_speed_rad_s).max(axis=1)
    go_t = np.concatenate([[0.0], np.cumsum(dt)])
    dwell = THROUGH_DWELL_S
    rows_leg = [A, A, A, *q_leg[1:], C, *q_leg[::-1][1:]]
    rows_arm = [q_arm[0], q_arm[0], q_arm[0], *q_arm[1:], q_arm[-1], *q_arm[::-1][1:]]
    t1 = SETTLE_S
    t2 = t1 + dwell + go_t[-1]
    t = [0.0, t1, t1 + dwell, *(t1 + dwell + go_t[1:]), t2 + dwell, *(t2 + dwell + (go_t[-1] - go_t[::-1][1:]))]
    measure = np.zeros(len(t), int)
    measure[1], measure[2 + m - 1] = 1, 2
    session = _session(
        (setup.chain.joint_names, setup.measurer.joint_names), np.array(rows_leg), np.array(rows_arm), np.array(t), measure
    )
    out = ROOT / "examples" / "through_iiwa"
    out.mkdir(exist_ok=True)
    files = session_files(session)
    for name in ("session.csv", "leg_trajectory.yaml"):
        (out / name).write_text(files[name], encoding="utf-8")
    (out / "poses.csv").write_text(write_pose_list_text(setup.chain.joint_names, np.stack([A, C])), encoding="utf-8")


def short_session() -> None:
    """``tests/data/rehearsal_session/``: two poses and home chained by the planner, fast moves, short dwells.

    (Home is given: with home = the first pose, ``check_session`` writes two trajectory points at 0 s.)"""
    text = (ROOT / "examples" / "setup.toml").read_text(encoding="utf-8")
    text += "\n[session]\nspeed_fraction = 0.4\ndwell_s = 1.2\n"
    out = ROOT / "tests" / "data" / "rehearsal_session"
    out.mkdir(parents=True, exist_ok=True)
    (out / "setup.toml").write_text(text, encoding="utf-8")
    setup = parse_setup(tomllib.loads(text), str(out / "setup.toml"))
    poses = read_poses(ROOT / "examples" / "plan.csv", setup.chain.joint_names)
    session = check_session(setup, poses.q_rad[[8, 21]], home_rad=poses.q_rad[7])
    files = session_files(session)
    (out / "session.csv").write_text(files["session.csv"], encoding="utf-8")
    (out / "leg_trajectory.yaml").write_text(_still_dwells(files["leg_trajectory.yaml"]), encoding="utf-8")


def _still_dwells(text: str) -> str:
    """The trajectory with zero velocity at both points of every dwell (today's planner gives the second
    point the next move's speed, and the controller's spline then drifts through the dwell)."""
    doc = yaml.safe_load(text)
    points = doc["points"]
    for a, b in itertools.pairwise(points):
        if a["positions"] == b["positions"]:
            a["velocities"] = [0.0] * len(a["positions"])
            b["velocities"] = [0.0] * len(b["positions"])
    lines = text.split("points:")[0].splitlines() + ["points:"]
    for p in points:
        lines.append("  - positions: [" + ", ".join(repr(float(v)) for v in p["positions"]) + "]")
        lines.append("    velocities: [" + ", ".join(repr(float(v)) for v in p["velocities"]) + "]")
        t = p["time_from_start"]
        lines.append(f"    time_from_start: {{sec: {t['sec']}, nanosec: {t['nanosec']}}}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    through_iiwa()
    short_session()
