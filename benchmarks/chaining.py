"""The plan's session chaining, old code against new in one run, and whether they chain the same session.

Plans the example setup's design once (``--poses`` poses from a pool of ``--pool``,
this checkout, no session), then chains it (``chain_design``, the session stage of
``optcal plan``) with this checkout's planner and with a base commit's (a temporary
git worktree of ``--base``; each tree's own ``planners/``), in alternating
subprocesses, ``--repeats`` times each. Prints every wall time and CPU time [s] (on a
shared machine the wall times sway with the others' load), the median of each, the
ratios, and a digest of every field of the sessions (timings aside) with the pool rows
chained: the two must be equal (exit 1 when not).

Each is also run on this checkout pinned to one core (``new, 1 core``: its forked workers then run
nothing; every call runs in the process itself), and every CPU time counts the forked workers too.

Also the branch ranking alone (``choose_branch`` on the design's nodes; issue 28's
"all-pairs coarse check" per branch), old against new the same way; and (``--kernels``) the
per-waypoint kernels the check runs on every batch (forward kinematics, capsule placement, clearance,
the IK's preparation and solution, the limit reasons, a whole waypoint evaluation), CPU time per
1000 waypoints (the least of the repeats, each a mean of many calls: little swayed by the load), with a
digest of their outputs (equal in both trees).

``--plan`` (``--only-plan``: it alone): also the whole ``optcal plan --poses N`` command (with the session,
``OPTCAL_CACHE=off``), its wall time and printed session stage, old against new the same way.

Run: ``.venv/bin/python benchmarks/chaining.py [--base 249661a] [--repeats 3] [--poses 30] [--pool 20000] [--kernels] [--plan]``;
pin the threads (``OPENBLAS_NUM_THREADS=1`` ...) and give the load average with the figures.
"""

from __future__ import annotations

import argparse
import os
import pickle
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from output_identity import TREE_FOLDERS  # noqa: E402

# Runs in a subprocess on one tree, after TREE_FOLDERS: optcal.planners from that tree's planners/.
_CHAIN = """
import dataclasses, hashlib, pickle, time
args_file, what = sys.argv[1:3]
import numpy as np
from optcal.planners.session.session_chaining import chain_design
from optcal.planners.session.session_branch import choose_branch
from optcal.planners.session.session_settings import session_settings_of
a, k = pickle.load(open(args_file, "rb"))

def enc(v, depth=0):
    if isinstance(v, np.ndarray):
        return v.tobytes() if v.dtype != object else repr(v.tolist()).encode()
    if dataclasses.is_dataclass(v) and depth < 3:
        return b"|".join(enc(getattr(v, f.name), depth + 1) for f in dataclasses.fields(v)
                         if f.name not in ("setup", "arm", "check_seconds"))
    if isinstance(v, (list, tuple)):
        return b"[" + b",".join(enc(x, depth + 1) for x in v) + b"]"
    r = repr(v)
    return b"<object>" if " at 0x" in r else r.encode()

import resource

def cpu_s():  # this process's and its ended children's (the forked workers)
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + r.ru_utime + r.ru_stime

t, c = time.perf_counter(), cpu_s()
if what == "chain":
    session, rows = chain_design(*a, **k)
    out = (session, np.asarray(rows))
elif what == "kernels":
    import json
    from optcal.kinematics.forward_kinematics import fk
    from optcal.planners.clearance.capsule_clearance import min_clearance, world_capsules
    from optcal.planners.session import session_arm as sa
    setup, q_pool = a[0], np.asarray(a[1])
    arm = sa.session_arm(setup, session_settings_of(setup), 0)
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, q_pool.shape[0], (2, 20))
    s = np.linspace(0.0, 1.0, 50)  # 20 moves of 50 waypoints: a check's batch
    q = (q_pool[i][:, None] + s[:, None] * (q_pool[j] - q_pool[i])[:, None]).reshape(-1, q_pool.shape[1])
    T = arm.flange_targets(q)
    prep = sa.prepare_targets(arm.arm, T, arm.branch)
    psi = rng.uniform(-np.pi, np.pi, q.shape[0])
    qa = sa.branch_solution(arm.arm, None, arm.branch, psi, prep)
    plan, lc, ac, ex = arm.bodies
    meas, T_wb = setup.planning_measurer(), setup.planning_frames()[0]
    legs, arms = world_capsules(lc, setup.chain, T_wb, q), world_capsules(ac, meas, np.eye(4), qa)
    kernels = {
        "fk (leg)": lambda: fk(setup.chain, q), "fk (iiwa)": lambda: fk(meas, qa),
        "capsules (leg)": lambda: world_capsules(lc, setup.chain, T_wb, q),
        "capsules (iiwa)": lambda: world_capsules(ac, meas, np.eye(4), qa),
        "min_clearance": lambda: min_clearance(legs, lc.radius_m, arms, ac.radius_m, exclude=ex).distance_m,
        "flange_targets": lambda: arm.flange_targets(q),
        "prepare_targets": lambda: sa.prepare_targets(arm.arm, T, arm.branch).coef,
        "branch_solution": lambda: sa.branch_solution(arm.arm, None, arm.branch, psi, prep),
        "limit_reasons": lambda: arm.limit_reasons(q, qa),
        "evaluate (a waypoint)": lambda: arm.evaluate(q, qa),
    }
    times, outs = {}, []
    for name, f in kernels.items():
        outs.append(f())
        best = np.inf
        for _ in range(5):
            c0 = time.process_time()
            for _ in range(40):
                f()
            best = min(best, (time.process_time() - c0) / 40)
        times[name] = 1e6 * best * 1000 / q.shape[0]
    print(json.dumps(times))
    out = outs
else:
    setup, q_pool, picked = a[0], a[1], a[4]
    arm, psi, q_arm, why = choose_branch(setup, session_settings_of(setup), q_pool[picked], np.arange(0))
    out = (arm.branch, psi, q_arm, why)
print(time.perf_counter() - t, cpu_s() - c, hashlib.sha256(enc(out)).hexdigest()[:16])
"""


def _chain_args(poses: int, pool: int, path: Path) -> None:
    """Plan the example's design (no session) and pickle ``chain_design``'s arguments as ``optcal plan`` passes them."""
    sys.path.insert(0, str(ROOT))
    from optcal.files.setup_file import read_setup_file
    from optcal.planners.plan import plan_chaining, session_plan

    setup = read_setup_file(ROOT / "examples" / "setup.toml")
    caught = []

    def keep(*a, **k):
        caught.append((a, k))
        raise _Caught

    plan_chaining.chain_design = keep  # only the arguments: the chaining itself runs in the subprocesses
    try:
        session_plan.plan_session(setup, poses, pool_size=pool, session=True)
    except _Caught:
        pass
    with open(path, "wb") as f:
        pickle.dump(caught[0], f)


class _Caught(Exception):
    pass


def _kernels(base: Path, args_file: Path, repeats: int, label: str) -> bool:
    """The per-waypoint kernels, old against new (alternating subprocesses): CPU µs per 1000 waypoints."""
    import json

    got: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    digests: dict[str, set[str]] = {"old": set(), "new": set()}
    for _ in range(repeats):
        for name, tree in (("old", base), ("new", ROOT)):
            done = _output(tree, args_file, "kernels")
            got[name].append(json.loads(done.splitlines()[-2]))
            digests[name].add(done.split()[-1])
    ok = digests["old"] == digests["new"] and len(digests["new"]) == 1
    print(f"per-waypoint kernels, CPU us per 1000 waypoints (the least of {repeats} runs), old ({label}) / new:")
    for k in got["new"][0]:
        old, new = min(r[k] for r in got["old"]), min(r[k] for r in got["new"])
        print(f"  {k:24s} {old:8.0f} {new:8.0f}   ratio {old / new:.2f}")
    print(f"  outputs: {'identical' if ok else 'DIFFERENT'} (digests {' '.join(sorted(digests['new']))})", flush=True)
    return ok


def _one_core() -> None:
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def _output(tree: Path, args_file: Path, what: str, one_core: bool = False) -> str:
    """The subprocess's output; ``one_core``: pinned to one core (this checkout's forked workers then run
    nothing: every call in the process itself)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-c", TREE_FOLDERS + _CHAIN, str(tree), str(args_file), what], cwd=tree,
                          env=env, capture_output=True, text=True, check=True,
                          preexec_fn=_one_core if one_core else None).stdout


def _busy_s() -> float:
    """CPU seconds the whole machine has been busy (every process, every core: ``/proc/stat``)."""
    with open("/proc/stat") as f:
        user, nice, system, _idle, _iowait, irq, softirq, steal = (int(x) for x in f.readline().split()[1:9])
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def wait_quiet(seconds: float) -> None:
    """Wait (up to ``seconds``) until the machine's other processes have run under :data:`QUIET` of a core
    for half a second: runs on a shared machine then start when the others pause."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        busy = _busy_s()
        time.sleep(0.5)
        if (_busy_s() - busy) / 0.5 < QUIET:
            return


def _children_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(tree: Path, args_file: Path, what: str, one_core: bool = False) -> tuple[float, float, str, float]:
    """``(wall [s], CPU [s], digest, others [s])``; the CPU is the process's and its forked workers'; others:
    what the other processes of the machine ran meanwhile, CPU seconds per second (0: a quiet machine;
    1: another process kept a core busy)."""
    wait_quiet(_WAIT_S)
    busy, ours, t = _busy_s(), _children_s(), time.perf_counter()
    seconds, cpu, digest = _output(tree, args_file, what, one_core).split()[-3:]
    others = (_busy_s() - busy - (_children_s() - ours)) / (time.perf_counter() - t)
    return float(seconds), float(cpu), digest, max(others, 0.0)


_RUNS = (("old", False), ("new", False), ("new, 1 core", True))
"""The runs compared: the base and this checkout on every core, and this checkout on one core."""

QUIET = 0.15
"""The other processes' load (CPU seconds per second) under which a run counts as quiet."""

_WAIT_S = 0.0  # --quiet-wait: how long each run waits for the others to pause


def _medians(runs: dict[str, list[tuple[float, float, float]]]) -> list[tuple[str, dict[str, list[float]] | None]]:
    """``(which, {name: [median of field 0, of field 1]})`` over all runs and over the quiet ones (the third
    field, the others' load, under :data:`QUIET`); None where some run has none of them."""
    out: list[tuple[str, dict[str, list[float]] | None]] = []
    for which, keep in (("all runs", lambda o: True), (f"quiet runs (others < {QUIET})", lambda o: o < QUIET)):
        med = {name: [statistics.median(x) for x in zip(*[r[:2] for r in rs if keep(r[2])], strict=True)]
               for name, rs in runs.items()}
        out.append((which, None if any(len(m) < 2 for m in med.values()) else med))
    return out


def _compare(what: str, title: str, base: Path, args_file: Path, args: argparse.Namespace) -> bool:
    """One measurement, old against new (and new on one core), interleaved; True where the results are identical.
    Prints every run's wall and CPU time and the others' load during it, the medians of all runs, and of the
    quiet ones (the other processes under :data:`QUIET` of a core), where there are."""
    runs: dict[str, list[tuple[float, float, float]]] = {name: [] for name, _ in _RUNS}
    digests: set[str] = set()
    for _ in range(args.repeats):  # interleaved: the machine's load falls on all alike
        for name, one_core in _RUNS:
            t, c, d, others = _run(base if name == "old" else ROOT, args_file, what, one_core)
            runs[name].append((t, c, others))
            digests.add(d)
    print(f"{title}, example setup, {args.poses} poses, pool {args.pool}, load {os.getloadavg()[0]:.2f}:")
    for name, _ in _RUNS:
        label = args.base if name == "old" else "this checkout" + (", one core" if name != "new" else ", every core")
        print(f"  {name} ({label}): wall/CPU/others " + " ".join(f"{t:.2f}/{c:.2f}/{o:.2f}" for t, c, o in runs[name]))
    for which, med in _medians(runs):
        if med is None:
            print(f"  {which}: none of some run")
            continue
        print(f"  {which}, medians wall/CPU [s]: " + ", ".join(f"{n} {m[0]:.2f}/{m[1]:.2f}" for n, m in med.items())
              + f"; old / new {med['old'][0] / med['new'][0]:.2f} (wall, every core), "
              f"{med['old'][0] / med['new, 1 core'][0]:.2f} (wall, one core), "
              f"{med['old'][1] / med['new, 1 core'][1]:.2f} (CPU, one core)")
    print(f"  {'identical' if len(digests) == 1 else 'DIFFERENT'} results (digests {' '.join(sorted(digests))})", flush=True)
    return len(digests) == 1


_PLAN = TREE_FOLDERS + """
sys.argv[0] = "optcal"
runpy.run_module("optcal", run_name="__main__", alter_sys=True)
"""


def _plan(base: Path, args: argparse.Namespace, tmp: Path) -> None:
    """The whole ``optcal plan --poses N`` (with the session, designs computed: ``OPTCAL_CACHE=off``), old
    against new (and new on one core), interleaved: the process's wall time and its printed session stage."""
    import re

    runs: dict[str, list[tuple[float, float, float]]] = {name: [] for name, _ in _RUNS}
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "OPTCAL_CACHE": "off"}
    for r in range(args.repeats):
        for name, one_core in _RUNS:
            tree = base if name == "old" else ROOT
            out = tmp / f"plan-{name.replace(', ', '-').replace(' ', '')}-{r}"
            cmd = [sys.executable, "-c", _PLAN, str(tree), "plan", "--setup", "examples/setup.toml", "--poses",
                   str(args.poses), "--out", str(out)]
            wait_quiet(_WAIT_S)
            busy, ours, t = _busy_s(), _children_s(), time.perf_counter()
            done = subprocess.run(cmd, cwd=tree, env={**env, "PYTHONPATH": str(tree)}, capture_output=True, text=True,
                                  check=True, preexec_fn=_one_core if one_core else None)
            wall = time.perf_counter() - t
            others = max((_busy_s() - busy - (_children_s() - ours)) / wall, 0.0)
            stage = re.search(r"session (\d+\.\d+) s", done.stdout)
            runs[name].append((wall, float(stage.group(1)) if stage else float("nan"), others))
    print(f"optcal plan --poses {args.poses} (OPTCAL_CACHE=off), load {os.getloadavg()[0]:.2f}:")
    for name, _ in _RUNS:
        print(f"  {name}: whole/session stage/others " + " ".join(f"{w:.2f}/{s:.2f}/{o:.2f}" for w, s, o in runs[name]))
    for which, med in _medians(runs):
        if med is None:
            print(f"  {which}: none of some run")
            continue
        print(f"  {which}, medians whole/session [s]: " + ", ".join(f"{n} {m[0]:.2f}/{m[1]:.2f}" for n, m in med.items())
              + f"; session old / new {med['old'][1] / med['new'][1]:.2f} (every core), "
              f"{med['old'][1] / med['new, 1 core'][1]:.2f} (one core)", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="249661a", help="the commit to compare with (default: before issue 28a)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--poses", type=int, default=30)
    parser.add_argument("--pool", type=int, default=20000)
    parser.add_argument("--kernels", action="store_true", help="also the per-waypoint kernels, CPU per 1000 waypoints")
    parser.add_argument("--plan", action="store_true", help="also the whole optcal plan command and its session stage")
    parser.add_argument("--only-plan", action="store_true", help="the whole optcal plan command alone")
    parser.add_argument("--quiet-wait", type=float, default=0.0,
                        help="seconds each run waits at most for the machine's other processes to pause")
    parser.add_argument("--skip-branch", action="store_true", help="not the branch ranking alone")
    args = parser.parse_args(argv)
    global _WAIT_S
    _WAIT_S = args.quiet_wait
    same = True
    with tempfile.TemporaryDirectory() as tmp:
        args_file = Path(tmp) / "chain_args.pkl"
        _chain_args(args.poses, args.pool, args_file)
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), args.base], cwd=ROOT, check=True)
        try:
            if args.plan or args.only_plan:
                _plan(base, args, Path(tmp))
            if args.kernels:
                same &= _kernels(base, args_file, args.repeats, args.base)
            chains = [] if args.only_plan else [("chain", "chain_design (the plan's session stage)")]
            chains += [] if args.only_plan or args.skip_branch else [("branch", "choose_branch (the branch ranking)")]
            for what, title in chains:
                same &= _compare(what, title, base, args_file, args)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
