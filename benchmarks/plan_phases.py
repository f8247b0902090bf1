"""Where ``optcal plan --poses 30`` spends its time: each phase's wall clock, its CPU here and its forked workers'.

Runs ``optcal plan --setup examples/setup.toml --poses 30`` (with the session, ``OPTCAL_CACHE=off``, one BLAS
thread) in fresh processes of this tree and of a git worktree of ``--base`` (each tree's own ``optcal/``,
``planners/`` and ``reports/``, as ``scripts/output_identity.py`` runs them), alternating, ``--repeats``
times, a tracer around the plan's phases (the pool, the information blocks, the selection, the session's
branch choice, move graph, tour and assembly, the files). Prints per phase the median wall time, the CPU
of the process itself and the CPU of the workers it forked and collected during the phase (a phase whose
workers' CPU is near its wall time keeps the second core busy; one whose process CPU is near its wall
time and whose workers' is near 0 runs on one core), old against new. A phase a tree does not have is
left blank. The phases nest: the session's rows are parts of "session (chain_design)".

Run: ``.venv/bin/python benchmarks/plan_phases.py [--base 110f4ff] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scripts.output_identity import TREE_FOLDERS  # noqa: E402

PHASES = [  # (module, function, what it is), in the order the plan runs them
    ("optcal.planners.plan.session_plan", "_candidates", "pool and feasibility"),
    ("optcal.planners.plan.session_plan", "_information", "information blocks"),
    ("optcal.planners.plan.plan_design", "optimised_design", "selection and bounds"),
    ("optcal.planners.session.session_chaining", "chain_design", "session (chain_design)"),
    ("optcal.planners.session.session_branch", "choose_branch", "  branch choice"),
    ("optcal.planners.session.move_graph", "move_times_beside", "  move graph, swaps ahead"),
    ("optcal.planners.session.session_chaining", "_tour", "  tour on the prior corners"),
    ("optcal.planners.session.session_assembly", "assemble_session", "  assembly"),
    ("optcal.app.commands.cli_output", "job_files", "files"),
]

_TRACER = TREE_FOLDERS + """
import importlib, json, resource, time
T0 = time.perf_counter()
from optcal.app.cli import main
phases = json.loads(sys.argv.pop(1))
log = {}

def children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime

def traced(f, what):
    def run(*args, **kwargs):
        t, c, w = time.perf_counter(), time.process_time(), children()
        try:
            return f(*args, **kwargs)
        finally:
            wall, cpu, workers = time.perf_counter() - t, time.process_time() - c, children() - w
            got = log.setdefault(what, [0.0, 0.0, 0.0])
            got[0], got[1], got[2] = got[0] + wall, got[1] + cpu, got[2] + workers
    return run

for module, name, what in phases:
    try:
        mod = importlib.import_module(module)
    except ImportError:
        continue
    f = getattr(mod, name, None)
    if f is None:
        continue
    wrapped = traced(f, what)
    for other in list(sys.modules.values()):  # every binding of the function, the importers' too
        if getattr(other, "__name__", "").startswith("optcal") and getattr(other, name, None) is f:
            setattr(other, name, wrapped)
before_main = time.perf_counter() - T0
t = time.perf_counter()
main(sys.argv[1:])
log["whole plan (after the imports)"] = [time.perf_counter() - t, None, None]
log["interpreter and imports"] = [before_main, None, None]
print(json.dumps(log))
"""


def _run(tree: Path, out: Path) -> dict[str, list[float | None]]:
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "OPTCAL_CACHE": "off"}
    args = [sys.executable, "-c", _TRACER, str(tree), json.dumps(PHASES),
            "plan", "--setup", "examples/setup.toml", "--poses", "30", "--out", str(out)]
    done = subprocess.run(args, cwd=tree, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


def _cell(runs: list[dict[str, list[float | None]]], what: str, k: int) -> str:
    values = [r[what][k] for r in runs if what in r and r[what][k] is not None]
    return f"{statistics.median(values):6.2f}" if values else " " * 6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--base", default="110f4ff", help="the commit to compare with (default 110f4ff)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per tree (default 3); medians printed")
    args = parser.parse_args()
    runs: dict[str, list[dict[str, list[float | None]]]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), args.base], cwd=ROOT, check=True)
        # bytecode for the worktree, as bootstrap.sh compiles this tree's: where PYTHONDONTWRITEBYTECODE is
        # set, the old tree's imports would otherwise compile every module on every run
        subprocess.run([sys.executable, "-m", "compileall", "-q", "-j", "0", *(str(base / d) for d in
                        ("optcal", "planners", "reports"))], check=True, stdout=subprocess.DEVNULL)
        try:
            for i in range(args.repeats):
                for name in ("old", "new") if i % 2 == 0 else ("new", "old"):
                    tree = base if name == "old" else ROOT
                    runs[name].append(_run(tree, Path(tmp) / f"{name}{i}"))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    print(f"== optcal plan --poses 30: {args.base} (old) against this tree (new), median of {args.repeats}, "
          f"load average {os.getloadavg()[0]:.2f} ==")
    print(f"{'phase':<34} {'old: wall':>9} {'here':>6} {'workers':>7}   {'new: wall':>9} {'here':>6} {'workers':>7}")
    for what in ["interpreter and imports", "whole plan (after the imports)", *[p[2] for p in PHASES]]:
        old = [_cell(runs["old"], what, k) for k in range(3)]
        new = [_cell(runs["new"], what, k) for k in range(3)]
        print(f"{what:<34} {old[0]:>9} {old[1]:>6} {old[2]:>7}   {new[0]:>9} {new[1]:>6} {new[2]:>7}")


if __name__ == "__main__":
    main()
