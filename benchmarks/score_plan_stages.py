"""What a user of ``optcal score`` and ``optcal plan`` waits for besides the design and the chaining, old against new.

Issue 28's stages of the feasible pool, the score's other stages and imports, and the plan's
export, each timed in fresh processes of this tree and of a git worktree of ``--base`` (each
tree's own ``planners/``, as scripts/output_identity.py runs them), alternating (old first, then
new first, ...), ``--repeats`` times, one BLAS thread and ``OPTCAL_CACHE=off``:

- ``score``: ``optcal score --setup examples/setup.toml --data examples/plan.csv`` as the CLI
  runs it, in one process: the imports, the setup and data, the problem and its indices, the
  feasible pool, the dataset's own poses' workspace, the pool's information blocks, the optimised
  design of the same size (another engineer's work: shown, not counted in "the rest"), the rest of
  the scoring (weakest directions, leverage), score.json, the summary and the writing; and the
  whole process from outside;
- ``plan``: the plan's feasible pool (``feasible_pool(setup, 20000)``), its information blocks
  (``design_information`` of the pool as ``plan_session`` makes them) and the session's export
  (``session_files`` of the example's 30-pose session, planned once here and pickled); in the new
  tree also the pool and the export with one and with two cores forced (by default they take the
  idle cores, ``optcal.forked_calls.idle_cores``, which the load decides), each checked equal to
  the default's.

- ``in-process`` (first): the functions changed (``shared_workspace`` on one core,
  ``design_information``, ``session_files`` on one core), the base's modules loaded beside this
  tree's in one process and called alternately: least and median wall and CPU, and whether they
  return the same (less swayed by the others' load than fresh processes are).

Each tree runs once untimed first (its bytecode written: a fresh worktree has none). Per stage
the median wall time, the median CPU time (this process and its forked workers), old,
new and the ratio; the load average before and after; and whether both trees gave the same bytes
(score.json, the pool, the blocks, the session files): exit 1 when not.

Run: ``.venv/bin/python benchmarks/score_plan_stages.py --base 52d7b98 [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import json
import os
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

# Runs in a subprocess on one tree, after TREE_FOLDERS; argv: tree (popped), what, out folder, session pickle.
_STAGES = """
import hashlib, json, os, time
stages = {}

def cpu():
    t = os.times()
    return time.process_time() + t.children_user + t.children_system

def add(name, wall, used):
    s = stages.setdefault(name, [0.0, 0.0])
    s[0] += wall
    s[1] += used

def timed(name, f):
    def wrapper(*a, **k):
        t, c = time.perf_counter(), cpu()
        try:
            return f(*a, **k)
        finally:
            add(name, time.perf_counter() - t, cpu() - c)
    return wrapper

last = [time.perf_counter(), cpu()]
def mark(name):
    t, c = time.perf_counter(), cpu()
    add(name, t - last[0], c - last[1])
    last[:] = [t, c]

what, out, session_file = sys.argv[1], sys.argv[2], sys.argv[3]
digest = hashlib.sha256()
if what == "score":
    import optcal.app.cli
    mark("import: the CLI")
    from optcal.app.output_set import write_output_set
    from optcal.app import score_job
    import optcal.planners.scoring.dataset_score as ds
    mark("import: the score job")
    score_job.as_setup = timed("setup and data", score_job.as_setup)
    score_job.as_poses = timed("setup and data", score_job.as_poses)
    inner = {"feasible pool": "feasible_pool", "own poses' workspace": "shared_workspace",
             "problem and indices": "design_information", "optimised design (not this work)": "optimised_design"}
    for name, attr in inner.items():
        setattr(ds, attr, timed(name, getattr(ds, attr)))
    ds.build_problem = timed("problem and indices", ds.build_problem)
    ds.DesignInformation.evaluated = timed("pool information blocks", ds.DesignInformation.evaluated)
    job = score_job.score("examples/setup.toml", "examples/plan.csv")
    mark("score_dataset")
    files = job.files()
    mark("score.json")
    job.summary()
    mark("summary")
    write_output_set(out, files, job.inputs)
    mark("writing")
    inside = sum(stages[k][0] for k in (*inner, "setup and data", "pool information blocks") if k in stages)
    used = sum(stages[k][1] for k in (*inner, "setup and data", "pool information blocks") if k in stages)
    wall, c = stages.pop("score_dataset")
    stages["the rest of the scoring"] = [wall - inside, c - used]
    digest.update(files["score.json"].encode())
else:
    import pickle
    import numpy as np
    from optcal.files.setup_file import read_setup_file
    from optcal.identification.design_information import design_information
    from optcal.kinematics.forward_kinematics import fastest_backend
    from optcal.planners.plan.plan_design import design_problem
    from optcal.planners.pool.feasible_pool import feasible_pool
    from optcal.planners.session.session_export import session_files
    setup = read_setup_file("examples/setup.toml")
    mark("imports and setup")
    pool = feasible_pool(setup, 20000)
    mark("feasible pool")
    info = design_information(design_problem(setup, pool.q_rad, fastest_backend(pool.size)))
    mark("information blocks")
    with open(session_file, "rb") as f:
        session, loads = pickle.load(f)
    mark("(the session unpickled)")
    texts = session_files(session, loads)
    mark("session export")
    for a in (pool.q_rad, pool.q_measurer_rad, pool.index, pool.feasibility.reason, info.blocks):
        digest.update(np.ascontiguousarray(a).tobytes())
    for name in sorted(texts):
        digest.update(texts[name].encode())
    import optcal.forked_calls as fc
    if hasattr(fc, "idle_cores"):  # this round's trees: the split forced each way (the default follows the load)
        import optcal.planners.pool.shared_workspace as sw
        import optcal.planners.session.session_export as se
        for cores in (1, 2):
            sw.idle_cores = se.idle_cores = lambda cores=cores: cores
            mark("(between)")
            same = feasible_pool.__wrapped__(setup, 20000)
            mark(f"feasible pool, {cores} core(s) forced")
            same_texts = session_files(session, loads)
            mark(f"session export, {cores} core(s) forced")
            assert same_texts == texts and same.q_measurer_rad.tobytes() == pool.q_measurer_rad.tobytes()
        stages.pop("(between)")
print(json.dumps({"stages": stages, "digest": digest.hexdigest()[:16]}))
"""


# Runs in one process of this tree; argv: base tree, session pickle, repeats. The changed functions of
# the base (its shared_workspace, design_information and session_export modules, loaded under other
# names beside this tree's) against this tree's, alternating call by call.
_IN_PROCESS = """
import importlib.util, json, pickle, statistics, sys, time
import numpy as np
base, session_file, repeats = sys.argv[1], sys.argv[2], int(sys.argv[3])

def old(name, rel):
    spec = importlib.util.spec_from_file_location(name, f"{base}/{rel}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module

from optcal.files.setup_file import read_setup_file
from optcal.identification import design_information as new_di
from optcal.planners.plan.plan_design import design_problem
from optcal.planners.pool import shared_workspace as new_sw
from optcal.planners.pool.candidates import candidate_pool
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.session import session_export as new_se
old_sw = old("old_shared_workspace", "planners/pool/shared_workspace.py")
old_di = old("old_design_information", "optcal/identification/design_information.py")
old_se = old("old_session_export", "planners/session/session_export.py")
setup = read_setup_file("examples/setup.toml")
chain = setup.chain
q, _ = candidate_pool(chain.lower_rad, chain.upper_rad, 20000, plan_settings(setup).joint_margin_rad, 0)
feasible = q[new_sw.shared_workspace(setup, q, workers=1).ok]
problem = design_problem(setup, feasible, "numpy")
with open(session_file, "rb") as f:
    session, loads = pickle.load(f)
new_se.idle_cores = lambda: 1  # one process: the computation, not the split
cases = {
    "feasible pool (shared_workspace, 20000)": (lambda: old_sw.shared_workspace(setup, q),
                                                lambda: new_sw.shared_workspace(setup, q, workers=1)),
    "information blocks (design_information)": (lambda: old_di.design_information(problem).blocks,
                                                lambda: new_di.design_information(problem).blocks),
    "session export (session_files)": (lambda: old_se.session_files(session, loads),
                                       lambda: new_se.session_files(session, loads)),
}
out = {}
for name, (f_old, f_new) in cases.items():
    a, b = f_old(), f_new()
    same = (a == b) if isinstance(a, dict) else (a.ok.tobytes() == b.ok.tobytes() and
        a.q_measurer_rad.tobytes() == b.q_measurer_rad.tobytes() and list(a.reason) == list(b.reason)
        if hasattr(a, "ok") else a.tobytes() == b.tobytes())
    times = {"old": [], "new": []}
    for k in range(repeats):
        for which, f in ((("old", f_old), ("new", f_new)) if k % 2 == 0 else (("new", f_new), ("old", f_old))):
            t, c = time.perf_counter(), time.process_time()
            f()
            times[which].append((time.perf_counter() - t, time.process_time() - c))
    out[name] = {"same": bool(same), **{w: [min(x[i] for x in v) for i in (0, 1)] + [statistics.median(x[i] for x in v)
                 for i in (0, 1)] for w, v in times.items()}}
print(json.dumps(out))
"""


def _in_process(base: Path, session: Path, repeats: int, ref: str) -> bool:
    """The changed functions, old (``ref``) against new in one process, alternating: least and median."""
    done = subprocess.run([sys.executable, "-c", _IN_PROCESS, str(base), str(session), str(repeats)], cwd=ROOT,
                          env=_env(ROOT), capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"the in-process comparison failed:\n{done.stderr}")
    got = json.loads(done.stdout.splitlines()[-1])
    print(f"in one process, old ({ref}) and new alternating, {repeats} calls each, one core: least / median [s]")
    print(f"  {'function':42s} {'old wall':>15s} {'new wall':>15s} {'old CPU':>15s} {'new CPU':>15s}  ratio")
    for name, r in got.items():
        (ow, oc, mow, moc), (nw, nc, mnw, mnc) = r["old"], r["new"]
        print(f"  {name:42s} {ow:7.3f} {mow:7.3f} {nw:7.3f} {mnw:7.3f} {oc:7.3f} {moc:7.3f} {nc:7.3f} {mnc:7.3f}  "
              f"{moc / mnc:.2f} (median CPU){'' if r['same'] else '  DIFFERENT'}")
    return all(r["same"] for r in got.values())


def _session(path: Path) -> None:
    """Plan the example's 30-pose session with this checkout and pickle it with its loads."""
    code = (
        "import pickle, sys\nfrom optcal.app.plan_job import plan\n"
        "job = plan('examples/setup.toml', 30)\n"
        "with open(sys.argv[1], 'wb') as f:\n    pickle.dump((job.planned.session, job._session_loads()), f)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(path)], cwd=ROOT, env=_env(ROOT), check=True)


def _env(tree: Path) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "OPTCAL_CACHE": "off"}
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as a user runs it: bytecode written and read
    return env


def _run(tree: Path, what: str, out: Path, session: Path) -> dict:
    """One fresh process of ``what`` on ``tree``: its stages, its digest and, from outside, its whole wall and CPU."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", TREE_FOLDERS + _STAGES, str(tree), what, str(out), str(session)],
                          cwd=tree, env=_env(tree), capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"{what} on {tree} failed:\n{done.stderr}")
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = json.loads(done.stdout.splitlines()[-1])
    used = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    forced = [v for k, v in result["stages"].items() if "forced" in k]  # extra runs only the new tree makes
    result["stages"]["the whole process (from outside, less forced runs)"] = [
        wall - sum(v[0] for v in forced), used - sum(v[1] for v in forced)]
    return result


def _report(what: str, runs: dict[str, list[dict]], base: str) -> bool:
    digests = {name: {r["digest"] for r in got} for name, got in runs.items()}
    same = digests["old"] == digests["new"] and len(digests["new"]) == 1
    print(f"{what}: median of {len(runs['new'])} runs, wall / CPU (with forked workers) [s]; old = {base}")
    print(f"  {'stage':40s} {'old wall':>9s} {'new wall':>9s} {'ratio':>6s}   {'old CPU':>8s} {'new CPU':>8s} {'ratio':>6s}")
    for stage in runs["new"][0]["stages"]:
        if stage not in runs["old"][0]["stages"]:  # forced settings only the new tree has
            nw, nc = (statistics.median(r["stages"][stage][k] for r in runs["new"]) for k in (0, 1))
            print(f"  {stage:40s} {'-':>9s} {nw:9.3f} {'':6s}   {'-':>8s} {nc:8.3f}")
            continue
        row = []
        for k in (0, 1):
            old = statistics.median(r["stages"][stage][k] for r in runs["old"])
            new = statistics.median(r["stages"][stage][k] for r in runs["new"])
            row.append((old, new, old / new if new > 0 else float("nan")))
        (ow, nw, rw), (oc, nc, rc) = row
        print(f"  {stage:40s} {ow:9.3f} {nw:9.3f} {rw:6.2f}   {oc:8.3f} {nc:8.3f} {rc:6.2f}")
    print(f"  outputs: {'identical' if same else 'DIFFERENT'} (digests old {' '.join(sorted(digests['old']))}, "
          f"new {' '.join(sorted(digests['new']))})", flush=True)
    return same


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="52d7b98", help="the commit to compare with (default: before this round)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--only", choices=["in-process", "score", "plan"], help="one of the three (default: all)")
    args = parser.parse_args(argv)
    load = os.getloadavg()
    same = True
    with tempfile.TemporaryDirectory() as tmp:
        session = Path(tmp) / "session.pkl"
        _session(session)
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), args.base], cwd=ROOT, check=True)
        try:
            if args.only in (None, "in-process"):
                same &= _in_process(base, session, args.repeats, args.base)
            for what in ("score", "plan"):
                if args.only not in (None, what):
                    continue
                runs: dict[str, list[dict]] = {"old": [], "new": []}
                for name, tree in (("old", base), ("new", ROOT)):  # untimed: each tree's bytecode written first
                    _run(tree, what, Path(tmp) / f"{what}_{name}_warm", session)
                for k in range(args.repeats):  # interleaved, the order swapped each time: the load falls on both
                    order = (("old", base), ("new", ROOT)) if k % 2 == 0 else (("new", ROOT), ("old", base))
                    for name, tree in order:
                        runs[name].append(_run(tree, what, Path(tmp) / f"{what}_{name}_{k}", session))
                same &= _report(what, runs, args.base)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    print(f"load average before {' '.join(f'{x:.2f}' for x in load)}, after "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores)")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
