"""The JointTrajectory YAML writer (leg_trajectory.yaml, compensated_trajectory.yaml): what a YAML 1.1 reader
(PyYAML, as ROS 2's Python tools) and optcal's own reader get back from it."""

from __future__ import annotations

import re

import numpy as np
import pytest
import yaml

from optcal.planners.session.controller_interpolation import (
    JointTrajectory,
    parse_joint_trajectory_yaml,
    written_trajectory,
    yaml_trajectory,
)
from optcal.planners.session.trajectory_yaml import joint_trajectory_yaml, time_from_start


def _trajectory(names, rates: int, seed: int = 0) -> JointTrajectory:
    rng = np.random.default_rng(seed)
    n, P = len(names), 9
    t = np.cumsum(rng.uniform(0.01, 2.0, P)) - 0.5
    t[0] = 0.0
    t[3] = 2.9999999996  # its nanoseconds round up into the next second
    t[4:] += 1.0
    q = rng.normal(size=(P, n))
    q[1, 0], q[2, 1] = 1e-05, -0.0
    v = rng.normal(size=(P, n)) * 1e-6 if rates >= 1 else None
    a = rng.normal(size=(P, n)) if rates >= 2 else None
    return JointTrajectory(tuple(names), t, q, v, a)


@pytest.mark.parametrize("rates", [0, 1, 2])
def test_the_written_trajectory_reads_back_number_for_number(rates):
    names = ["q1", "yes", "On", "1", "a b", "null", "hip:pitch"]  # words YAML 1.1 reads as bool, null, int
    traj = _trajectory(names, rates)
    text = joint_trajectory_yaml(traj)
    doc = yaml.safe_load(text)  # pure-Python PyYAML, YAML 1.1
    assert doc["joint_names"] == names and doc["header"] == {"frame_id": ""}
    for k, point in enumerate(doc["points"]):
        for key, arr in (("positions", traj.positions), ("velocities", traj.velocities),
                         ("accelerations", traj.accelerations)):
            if arr is None:
                assert key not in point
                continue
            assert all(isinstance(v, float) for v in point[key])
            assert np.array(point[key]).tobytes() == arr[k].tobytes()  # bit for bit, signed zeros too
        sec, nsec = point["time_from_start"]["sec"], point["time_from_start"]["nanosec"]
        assert 0 <= nsec < 1_000_000_000 and abs(sec + 1e-9 * nsec - traj.t_s[k]) <= 0.5e-9 + 1e-15
    back = parse_joint_trajectory_yaml(text)
    assert back.joint_names == tuple(names) and back.positions.tobytes() == traj.positions.tobytes()
    assert (back.velocities is None) == (traj.velocities is None)


def test_time_from_start_carries_rounded_nanoseconds():
    assert time_from_start(2.9999999996) == (3, 0)
    assert time_from_start(1.25) == (1, 250_000_000) and time_from_start(0.0) == (0, 0)


def _same(a: JointTrajectory, b: JointTrajectory) -> bool:
    def bits(x):
        return None if x is None else (x.shape, x.tobytes())

    return a.joint_names == b.joint_names and all(
        bits(getattr(a, f)) == bits(getattr(b, f)) for f in ("t_s", "positions", "velocities", "accelerations")
    )


@pytest.mark.parametrize("rates", [0, 1, 2])
def test_the_fast_reading_is_the_yaml_reading(rates):
    """A file in the layout optcal writes is read by regular expressions: bit for bit what PyYAML reads; any
    other text (quoted or YAML-word names, numbers YAML 1.1 reads otherwise, spacing, comments) goes to PyYAML."""
    traj = _trajectory(["q1", "q2", "hip_pitch"], rates, seed=rates)
    text = joint_trajectory_yaml(traj)
    fast = written_trajectory(text)
    assert fast is not None and _same(fast, yaml_trajectory(text))
    assert fast.positions.tobytes() == traj.positions.tobytes()  # (the times: to the nanosecond)
    old_style = text.replace("1.0e-05", "1e-05")  # as optcal wrote it before: a string to YAML 1.1, numpy reads it
    assert "1e-05" in old_style and _same(written_trajectory(old_style), yaml_trajectory(old_style))
    others = [
        text.replace("  - q2\n", '  - "q2"\n'),  # quoted
        text.replace("  - q2\n", "  - yes\n"),  # a bool to YAML 1.1
        text.replace("sec: 0,", "sec: 00,", 1),  # a leading zero (octal to YAML 1.1)
        text.replace("positions: [", "positions: [ ", 1),
        text + "# a comment\n",
        text.replace("\n", "\r\n"),
        text.replace("    time_from_start", "    effort: [0.0, 0.0, 0.0]\n    time_from_start", 1),
    ]
    for other in others:
        assert written_trajectory(other) is None, other[:200]
        parse_joint_trajectory_yaml(other)  # still read, through PyYAML
    integer = re.sub(r"positions: \[[^,\]]*", "positions: [-0", text, count=1)  # YAML 1.1: the integer 0, +0.0
    assert written_trajectory(integer) is None and np.signbit(yaml_trajectory(integer).positions[0, 0]) == 0
    if rates:  # a point without the others' rates: PyYAML's reading, and its error
        dropped = text.replace("    velocities:", "    dropped:", 1)
        assert written_trajectory(dropped) is None
    short = text.replace(", ", ",  ", 1)
    assert written_trajectory(short) is None
