"""Issue 28: the feasible pool's candidates shared between the cores (forked workers) give the verdicts of
one process, bit for bit; the numeric IK (its seeds drawn per call) is never shared."""

import os
import subprocess
import sys
import time

import pytest

import optcal.forked_calls as forked_calls
import optcal.planners.pool.shared_workspace as sw
from optcal.errors import ArgumentError
from optcal.files.setup_file import read_setup_file
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.pool.candidates import candidate_pool
from tests.test_setup_file import EXAMPLE

FIELDS = ("ok", "q_measurer_rad", "measurer_margin_rad", "clearance_m", "reason")


def _bits(feas):
    out = []
    for f in FIELDS:
        a = getattr(feas, f)
        out.append((a.dtype.str, a.shape, a.tobytes()))  # floats by their bits: NaN and -0.0 included
    return out, feas.method, feas.clearance_checked


@pytest.fixture(scope="module")
def candidates(tmp_path_factory):
    """The example's setup with a manipulability floor and a table: every verdict's branch is taken."""
    path = tmp_path_factory.mktemp("split") / "s.toml"
    path.write_text(EXAMPLE.read_text() + "\n[plan]\nmin_manipulability = 0.05\n" + (
        '\n[[plan.obstacles]]\nname = "table"\na_m = [0.2, -1.0, 0.35]\nb_m = [0.2, 1.0, 0.35]\nradius_m = 0.1\n'
    ))
    setup = read_setup_file(path)
    chain = setup.chain
    q, _ = candidate_pool(chain.lower_rad, chain.upper_rad, sw.SPLIT_MIN + 905, plan_settings(setup).joint_margin_rad, 0)
    return setup, q


def test_shared_between_cores_the_verdicts_are_those_of_one_process(candidates, monkeypatch):
    setup, q = candidates
    parts = []
    real = forked_calls.call_all
    monkeypatch.setattr(sw, "call_all", lambda calls, workers=None: parts.append(len(calls)) or real(calls, workers))
    one = sw.shared_workspace(setup, q, workers=1)
    assert parts == [1] and forked_calls.available_cores() >= 1
    assert set(one.reason) == set(sw.REASON_WORDS) - {"prior corner"}  # every branch taken
    parts.clear()
    two = sw.shared_workspace(setup, q, workers=2)
    assert parts == [2]  # the two halves, one round
    assert _bits(two) == _bits(one)
    parts.clear()
    odd = sw.shared_workspace(setup, q, workers=3, chunk_size=1200)  # five parts of 1200 rows or fewer, three a round
    assert parts == [3, 2]
    assert _bits(odd) == _bits(one)


def test_by_default_the_candidates_are_shared_between_the_idle_cores(candidates, monkeypatch):
    setup, q = candidates
    parts = []
    monkeypatch.setattr(sw, "call_all", lambda calls, workers=None: parts.append(len(calls)) or [c() for c in calls])
    monkeypatch.setattr(sw, "SPLIT_MIN", 12)
    for idle in (1, 2, 3):
        monkeypatch.setattr(sw, "idle_cores", lambda idle=idle: idle)
        sw.shared_workspace(setup, q[:12])
    assert parts == [1, 2, 3]


def test_idle_cores_are_the_cores_less_the_tasks_running_elsewhere_now(monkeypatch):
    monkeypatch.setattr(forked_calls, "available_cores", lambda: 4)
    monkeypatch.setattr(forked_calls.os, "getloadavg", lambda: (9.0, 9.0, 9.0))  # lagging: not asked
    for busy, idle in ((0, 4), (1, 3), (3, 1), (4, 1), (9, 1)):
        monkeypatch.setattr(forked_calls, "busy_elsewhere", lambda busy=busy: busy)
        assert forked_calls.idle_cores() == idle


def test_without_a_runnable_count_the_load_average_decides(monkeypatch):
    monkeypatch.setattr(forked_calls, "available_cores", lambda: 4)
    monkeypatch.setattr(forked_calls, "busy_elsewhere", lambda: None)
    for load, idle in ((0.0, 4), (0.4, 4), (1.4, 3), (1.6, 2), (3.2, 1), (9.0, 1)):
        monkeypatch.setattr(forked_calls.os, "getloadavg", lambda load=load: (load, 0.0, 0.0))
        assert forked_calls.idle_cores() == idle

    def unknown():
        raise OSError("no load average here")

    monkeypatch.setattr(forked_calls.os, "getloadavg", unknown)
    assert forked_calls.idle_cores() == 4


def test_busy_elsewhere_is_the_smallest_runnable_count_read_less_this_reader(tmp_path, monkeypatch):
    reads = iter(["3/120", "2/120", "4/121", "3/120", "2/119"])
    real_open = open

    def counted(path, mode="r"):
        (tmp_path / "loadavg").write_text(f"0.52 1.28 1.46 {next(reads)} 26817\n")
        return real_open(tmp_path / "loadavg", mode)

    monkeypatch.setattr(forked_calls, "open", counted, raising=False)
    assert forked_calls.busy_elsewhere() == 1  # min 2, this reader taken off
    monkeypatch.setattr(forked_calls, "_LOADAVG", str(tmp_path / "absent"))
    monkeypatch.delattr(forked_calls, "open")
    assert forked_calls.busy_elsewhere() is None
    (tmp_path / "garbled").write_text("no fields here\n")
    monkeypatch.setattr(forked_calls, "_LOADAVG", str(tmp_path / "garbled"))
    assert forked_calls.busy_elsewhere() is None


@pytest.mark.skipif(not os.path.exists("/proc/loadavg"), reason="the runnable count is Linux's")
def test_a_process_spinning_beside_this_one_is_counted():
    spinner = subprocess.Popen([sys.executable, "-c", "import time\nt = time.time() + 5\nwhile time.time() < t: pass"])
    try:
        deadline = time.monotonic() + 3
        while forked_calls.busy_elsewhere() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert forked_calls.busy_elsewhere() >= 1
    finally:
        spinner.kill()
        spinner.wait()


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2"])
def test_a_bad_worker_count_names_the_rule(candidates, workers):
    setup, q = candidates
    with pytest.raises(ArgumentError, match=r"^workers must be a whole number"):
        sw.shared_workspace(setup, q[:3], workers=workers)


def test_few_candidates_and_the_numeric_ik_stay_in_this_process(candidates, monkeypatch):
    setup, q = candidates
    rounds = []
    monkeypatch.setattr(sw, "call_all", lambda calls, workers=None: rounds.append(len(calls)) or [c() for c in calls])
    sw.shared_workspace(setup, q[: sw.SPLIT_MIN - 1], workers=2)
    assert rounds == [1]
    chain = setup.planning_measurer()
    monkeypatch.setattr(sw, "reachability_method", lambda arm, backend: "numeric" if arm is chain else "?")
    rounds.clear()
    sw.shared_workspace(setup, q, workers=2, chunk_size=2000)  # per chunk, as one process computes them
    assert rounds == [1, 1, 1]
