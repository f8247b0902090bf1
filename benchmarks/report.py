"""Rendering the reports: the reports/ of a base commit against this checkout's, in the same run.

    .venv/bin/python benchmarks/report.py [--base 249661a] [--repeats 3] [--pool 10000] [--serial]
                                          [--kinds calibrate,plan,score,demo] [--inputs FILE] [--calls] [--demo]

Computes once, with this checkout, what each report reads: the calibration of
``examples/measurements.csv`` (``calibrate --report``), a 30-pose plan of the example setup
with a sweep 10:80 (``plan --report``), the score of the measurement file with ``--add 5
--monte-carlo 200`` (``score --report``) and the demo's stages (``optcal demo``'s report:
the plan, its score and the fits of its simulated session; ``--pool`` candidates). Then
renders each report in a fresh process per run, alternating the two trees (``reports/`` of
``--base``, exported with ``git archive``, or this checkout's; everything else is this
checkout's), and prints per report kind the median over the repeats of the report modules'
import and of the rendering (wall clock and the CPU of the process and its figure workers), old
against new, with the ratio. The load average is printed: the machine's other work shows in the
wall clock, less in the CPU. ``--serial``: every figure drawn in the report's own process (the
work itself, apart from how the workers share it); ``--calls``: instead of timing, the render profiled
once per tree in one process, its function calls, figure draws, constrained layouts and text
layouts counted; ``--inputs FILE``: the inputs kept in FILE and
read from it on the next run (all kinds at once).

``--demo``: instead, the whole ``optcal demo`` in both trees (``optcal/``, ``planners/`` and
``reports/`` of ``--base`` against this checkout's), alternating, a fresh process each, with
the design cache off: the median of each stage as the demo times it (the report stage among them:
the demo starts its plan's and score's figures while it goes on computing), the whole process and
its CPU with its figure workers'.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import pickle
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

KINDS = ("calibrate", "plan", "score", "demo")

# The child: optcal.reports from the tree given (a finder ahead of the editable install's), the
# inputs unpickled, the report's module imported and the report rendered, both timed.
_CHILD = """
import importlib.util, json, os, pickle, sys, time
reports, inputs, kind, serial = sys.argv[1:5]
class TreeReports:
    def find_spec(self, name, path=None, target=None):
        if name != "optcal.reports":
            return None
        return importlib.util.spec_from_file_location(
            name, f"{reports}/__init__.py", submodule_search_locations=[reports])
sys.meta_path.insert(0, TreeReports())
def one_core():  # the cores the figure workers see, in this tree (optcal.forked_calls) or an older one (figure_workers)
    for name in ("optcal.forked_calls", "optcal.reports.figure_workers"):
        try:
            importlib.import_module(name).available_cores = lambda: 1
        except ImportError:
            pass
with open(inputs, "rb") as f:
    job = pickle.load(f)[kind]
t0, c0 = time.perf_counter(), time.process_time()
if serial == "calls":  # one process, profiled: the function calls of the render and the figures' draws
    import cProfile, pstats
    one_core()
    module = importlib.import_module("optcal.reports." + {
        "calibrate": "calibration_report", "plan": "plan_report", "score": "score_report", "demo": "demo_report"}[kind])
    profile = cProfile.Profile()
    profile.enable()
    report = module.render_demo_report(*job) if kind == "demo" else job.render_report()
    profile.disable()
    stats = pstats.Stats(profile).stats
    count = lambda suffix, name: sum(v[1] for k, v in stats.items() if k[0].endswith(suffix) and k[2] == name)
    print(json.dumps({"calls": sum(v[1] for v in stats.values()), "draws": count("figure.py", "draw"),
                      "layouts": count("_constrained_layout.py", "do_constrained_layout"),
                      "text layouts": count("text.py", "_get_layout"), "figures": len(report.figures)}))
    sys.exit(0)
if serial == "1":  # one process draws every figure: the work itself, without the workers' share of the load
    one_core()
module = importlib.import_module("optcal.reports." + {
    "calibrate": "calibration_report", "plan": "plan_report", "score": "score_report", "demo": "demo_report"}[kind])
t1 = time.perf_counter()
report = module.render_demo_report(*job) if kind == "demo" else job.render_report()
t2 = time.perf_counter()
children = os.times()
cpu = time.process_time() - c0 + children.children_user + children.children_system
assert report.figures and report.html
print(json.dumps({"import": t1 - t0, "render": t2 - t1, "wall": t2 - t0, "cpu": cpu}))
"""


def _demo_inputs(pool: int) -> tuple:
    """The arguments the demo gives its report (its stages run once, into a folder thrown away)."""
    from optcal.app.demo import run_demo
    from optcal.reports import demo_report

    captured = []
    real = demo_report.render_demo_report

    def capture(*args, **kwargs):  # the figures the demo started drawing are not kept: only what they draw
        captured.append(args)
        return real(*args, **kwargs)

    demo_report.render_demo_report = capture
    try:
        with tempfile.TemporaryDirectory() as out:
            run_demo(Path(out) / "demo", pool_size=pool, echo=lambda *_: None)
    finally:
        demo_report.render_demo_report = real
    return captured[0]


def inputs(kinds: list[str], pool: int) -> dict:
    """Per report kind what it reads: a job (its ``render_report()``) or the demo's arguments."""
    import optcal

    setup = optcal.load_setup(ROOT / "examples" / "setup.toml")
    data = ROOT / "examples" / "measurements.csv"
    make = {
        "calibrate": lambda: optcal.calibrate(setup, data),
        "plan": lambda: optcal.plan(setup, 30, sweep=(10, 80)),
        "score": lambda: optcal.score(setup, data, add=5, monte_carlo=200),
        "demo": lambda: _demo_inputs(pool),
    }
    return {kind: make[kind]() for kind in kinds}


def base_reports(ref: str, into: Path) -> Path:
    """``reports/`` of ``ref`` exported into ``into`` (no worktree: only this folder differs)."""
    tar = subprocess.run(["git", "archive", ref, "reports"], cwd=ROOT, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        t.extractall(into, filter="data")
    return into / "reports"


# The child of --demo: optcal, its planners and its reports from the tree given, the demo run, its stages timed.
_DEMO_CHILD = """
import importlib.util, json, os, sys, time
tree, out, pool = sys.argv[1], sys.argv[2], int(sys.argv[3])
FOLDERS = {"optcal": "optcal", "optcal.planners": "planners", "optcal.reports": "reports"}
class Tree:
    def find_spec(self, name, path=None, target=None):
        if name not in FOLDERS:
            return None
        where = f"{tree}/{FOLDERS[name]}"
        return importlib.util.spec_from_file_location(name, f"{where}/__init__.py", submodule_search_locations=[where])
sys.meta_path.insert(0, Tree())
t0, c0 = time.perf_counter(), time.process_time()
from optcal.app.demo import run_demo
assert run_demo.__code__.co_filename.startswith(tree)
times = run_demo(out, pool_size=pool, echo=lambda *_: None)
children = os.times()
times["whole process (wall)"] = time.perf_counter() - t0
times["CPU, workers included"] = time.process_time() - c0 + children.children_user + children.children_system
print(json.dumps(times))
"""


def base_tree(ref: str, into: Path) -> Path:
    """``optcal/``, ``planners/`` and ``reports/`` of ``ref``, exported into ``into``."""
    tar = subprocess.run(["git", "archive", ref, "optcal", "planners", "reports"], cwd=ROOT, capture_output=True,
                         check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        t.extractall(into, filter="data")
    return into


def compare_demo(base: str, repeats: int, pool: int) -> None:
    """``optcal demo`` in both trees, alternating, a fresh process each: per stage the median, old against new."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "OPTCAL_CACHE": "off"}
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"old": base_tree(base, Path(tmp) / "base"), "new": ROOT}
        print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}; cores {os.cpu_count()}")
        runs: dict = {t: [] for t in trees}
        for r in range(repeats):
            for tree in (("old", "new") if r % 2 == 0 else ("new", "old")):  # alternated: both see the same load
                done = subprocess.run([sys.executable, "-c", _DEMO_CHILD, str(trees[tree]), f"{tmp}/demo_{tree}",
                                       str(pool)], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
                runs[tree].append(json.loads(done.stdout.strip().splitlines()[-1]))
        print(f"load average after:  {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"optcal demo, median of {repeats} runs per tree (old: {base}; new: this checkout) [s]")
    print(f"{'stage':<30} {'old':>7} {'new':>7} {'new/old':>8}")
    for stage in runs["new"][0]:
        old, new = (statistics.median(r[stage] for r in runs[t]) for t in ("old", "new"))
        print(f"{stage:<30} {old:7.2f} {new:7.2f} {new / old:8.2f}")


def run_once(reports: Path, inputs_file: Path, kind: str, serial: bool | str = False) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    mode = serial if isinstance(serial, str) else "1" if serial else "0"
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(reports), str(inputs_file), kind, mode],
        cwd=ROOT, env=env, capture_output=True, text=True, check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def print_calls(trees: dict, inputs_file: Path, kinds: list[str], base: str) -> None:
    """Per report kind, old against new: the render's function calls (cProfile, one process), figure draws,
    constrained layouts and text layouts."""
    print(f"one process, profiled (old: reports/ of {base}; new: this checkout's)")
    print(f"{'report':<10} {'what':<14} {'old':>9} {'new':>9} {'new/old':>8}")
    for kind in kinds:
        old, new = (run_once(trees[t], inputs_file, kind, "calls") for t in ("old", "new"))
        for what in ("figures", "draws", "layouts", "text layouts", "calls"):
            ratio = f"{new[what] / old[what]:8.2f}" if old[what] else "       -"
            print(f"{kind:<10} {what:<14} {old[what]:9d} {new[what]:9d} {ratio}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", default="249661a", help="the commit whose reports/ is 'old'")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--pool", type=int, default=10000, help="the demo's pool of candidates")
    parser.add_argument("--kinds", default=",".join(KINDS), help="comma-separated, of " + ", ".join(KINDS))
    parser.add_argument("--serial", action="store_true", help="every figure drawn in the report's own process")
    parser.add_argument("--calls", action="store_true", help="count calls (cProfile, one process) instead of timing")
    parser.add_argument("--inputs", type=Path, help="a pickle of the inputs: read if it exists, else made and kept")
    parser.add_argument("--demo", action="store_true",
                        help="instead: the whole demo in both trees (optcal/, planners/, reports/), its stages")
    args = parser.parse_args(argv)
    if args.demo:
        compare_demo(args.base, args.repeats, args.pool)
        return
    kinds = [k for k in args.kinds.split(",") if k]
    if not set(kinds) <= set(KINDS):
        parser.error(f"--kinds: {', '.join(sorted(set(kinds) - set(KINDS)))} unknown; give some of {', '.join(KINDS)}")
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"old": base_reports(args.base, Path(tmp) / "base"), "new": ROOT / "reports"}
        inputs_file = args.inputs or Path(tmp) / "inputs.pkl"
        if not inputs_file.exists():
            inputs_file.write_bytes(pickle.dumps(inputs(list(KINDS) if args.inputs else kinds, args.pool)))
        if args.calls:
            print_calls(trees, inputs_file, kinds, args.base)
            return
        print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}; cores {os.cpu_count()}")
        times: dict = {k: {t: [] for t in trees} for k in kinds}
        for _ in range(args.repeats):
            for kind in kinds:
                for tree, reports in trees.items():  # alternated: both see the same load
                    times[kind][tree].append(run_once(reports, inputs_file, kind, args.serial))
        print(f"load average after:  {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    how = "one process drawing every figure" if args.serial else "figures drawn by the report's workers"
    print(f"median of {args.repeats} runs per tree (old: reports/ of {args.base}; new: this checkout's), {how} [s]")
    print(f"{'report':<10} {'what':<22} {'old':>7} {'new':>7} {'new/old':>8}")
    for kind in kinds:
        for what, label in (("import", "import of the report"), ("render", "render (wall)"),
                            ("wall", "import + render (wall)"), ("cpu", "CPU, workers included")):
            old, new = (statistics.median(r[what] for r in times[kind][t]) for t in ("old", "new"))
            print(f"{kind:<10} {label:<22} {old:7.2f} {new:7.2f} {new / old:8.2f}")


if __name__ == "__main__":
    main()
