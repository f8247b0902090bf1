"""What a user waits for (issue 28): every row of the issue's table, this tree against a base commit, in one run.

Each command runs as a user runs it, a fresh ``optcal`` process from the tree's root, in
both trees: this checkout (its ``.venv``) and a git worktree of ``--base`` (default
``249661a``, main before this session's speed work) with its own interpreter environment, made once
under ``benchmarks/out/workflow/``: a venv whose site-packages are this venv's (a ``.pth``
file; this checkout's editable install left out) plus an editable install of the base
tree. The two trees' runs alternate (base first, then this one first, ...) so that the
load of other users falls on both alike; each figure is the median of ``--repeats``
runs, printed as old, new and old / new, with the load average before and after. Designs are
computed in every run (``OPTCAL_CACHE=off``: the old tree stores none, and a repeat would read them).

Rows: ``--version``, ``--help``; ``calibrate`` on ``examples/measurements.csv`` (with the
import floor of numpy, scipy.optimize and pinocchio beside it); ``plan --poses 30`` with
the session (left out by ``--no-session-row``: issue 24 rewrites the chaining) and
``--no-session`` (their stage times as the plan prints them), and the plan once more with no
BLAS thread count in its environment, as a user's shell has it (every other row runs with
BLAS pinned to one thread); ``score`` of
``examples/plan.csv`` (and, where one tree has ``--compare-plan``, ``score`` with its
comparison plan: that option there, the other tree's default); a report (``calibrate
--report`` less ``calibrate``; the demo's report stage); ``demo``. With ``--large``: ``calibrate`` of 1e6 measured rows (time and
peak RSS); with ``--tests``: the README's test command (``pytest -q``) in each tree.

Run: ``.venv/bin/python benchmarks/workflow.py [--base REF] [--repeats 3] [--no-session-row] [--large] [--tests] [--extra-only]``
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "benchmarks" / "out" / "workflow"
BASE = "249661a"

# the goals, per row (seconds unless said)
GOALS = {
    "optcal --version": "<= 0.3",
    "optcal --help": "<= 0.3",
    "calibrate (whole process)": "<= floor + 0.3",
    "plan --poses 30 (with session)": "<= 3",
    "plan --poses 30, no BLAS thread count set": "<= 3",
    "plan --no-session": "<= 1.5",
    "score of a 30-pose plan": "<= 1",
    "score with the comparison plan (old: its default)": "",
    "report (calibrate --report - calibrate)": "<= 2",
    "report stage of the demo": "<= 2",
    "demo": "<= 12",
    "calibrate 1e6 rows": "<= 60",
    "calibrate 1e6 rows, peak RSS [MB]": "<= 1000",
    "README test command": "<= 240",
}


@dataclass(frozen=True)
class Tree:
    """A source tree and the interpreter environment that runs it."""

    name: str
    root: Path
    bin: Path  # the venv's bin/ (python, optcal)


@dataclass(frozen=True)
class Run:
    seconds: float
    peak_mb: float
    stdout: str


_BLAS_COUNTS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "GOTO_NUM_THREADS")


def _env(blas_pinned: bool = True) -> dict:
    """The timed processes' environment: BLAS on one thread (``blas_pinned``) or, as in a user's shell, no
    thread count set (the new tree's command line then pins it itself: optcal/app/blas_threads.py)."""
    env = {k: v for k, v in os.environ.items() if k not in _BLAS_COUNTS}
    if blas_pinned:
        env.update({"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    env["OPTCAL_CACHE"] = "off"  # designs computed as in a first run, not read back from an earlier one's store
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's interpreter caches bytecode: measure that
    env.pop("PYTHONPATH", None)
    return env


def base_tree(ref: str) -> Tree:
    """The worktree of ``ref`` and its venv (made once; the worktree moved to ``ref`` if it differs)."""
    tree, venv = WORK / "base", WORK / "base-venv"
    WORK.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(["git", "rev-parse", ref], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
    if tree.exists():
        subprocess.run(["git", "checkout", "-q", "--detach", commit], cwd=tree, check=True)
    else:
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(tree), commit], cwd=ROOT, check=True)
    if not (venv / "bin" / "optcal").exists():
        subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
        ours = Path(sysconfig.get_paths()["purelib"])
        theirs = Path(
            subprocess.run(
                [str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                capture_output=True, text=True, check=True,
            ).stdout.strip()
        )
        # this venv's packages, and its .pth hooks (cmeel's pinocchio path), but not its editable optcal
        lines = [str(ours)] + [
            line
            for pth in sorted(ours.glob("*.pth"))
            if not pth.name.startswith("__editable__")
            for line in pth.read_text().splitlines()
            if line.startswith("import ")
        ]
        (theirs / "optcal_benchmark_deps.pth").write_text("\n".join(lines) + "\n")
        subprocess.run(
            [sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "-q", "--no-deps",
             "--no-build-isolation", "-e", str(tree)],
            check=True,
        )
    return Tree(f"base {commit[:7]}", tree, venv / "bin")


def run(tree: Tree, args: list[str], program: str = "optcal", blas_pinned: bool = True) -> Run:
    """One fresh process of ``program ARGS`` in the tree's root: wall seconds, its own peak RSS (:func:`_env`)."""
    with open(WORK / "last.stdout", "w+b") as out:
        t = time.perf_counter()
        child = subprocess.Popen([str(tree.bin / program), *args], cwd=tree.root, env=_env(blas_pinned), stdout=out, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(child.pid, 0)
        seconds = time.perf_counter() - t
        child.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read().decode(errors="replace")
    if child.returncode not in (0, 1):
        raise RuntimeError(f"{tree.name}: {program} {' '.join(args)} exited {child.returncode}:\n{text[-2000:]}")
    return Run(seconds, usage.ru_maxrss / 1024, text)


def _stage(text: str, stage: str) -> float | None:
    """A stage's seconds as optcal prints them (``plan``: 'time: ..., session 12.3 s'; the demo's table)."""
    found = re.search(rf"{re.escape(stage)}\s+(\d+(?:\.\d+)?) s\b", text)
    return float(found.group(1)) if found else None


def _rows(trees: list[Tree], repeats: int, say, session: bool = True) -> dict[str, dict[str, float]]:
    """Each row's median seconds per tree, the trees' runs interleaved."""
    out: dict[str, dict[str, list[float]]] = {}

    def note(row: str, tree: Tree, value: float | None) -> None:
        if value is not None:
            out.setdefault(row, {}).setdefault(tree.name, []).append(value)

    def out_dir(tree: Tree, name: str) -> str:
        folder = WORK / "runs" / tree.name.split()[0] / name
        shutil.rmtree(folder, ignore_errors=True)
        return str(folder)

    cal = ["calibrate", "--setup", "examples/setup.toml", "--data", "examples/measurements.csv"]
    # `score` plans its comparison design only with --compare-plan where the tree has that option
    compare_plan = {t.name: (["--compare-plan"] if "--compare-plan" in run(t, ["score", "--help"]).stdout else [])
                    for t in trees}
    if not any(compare_plan.values()):
        compare_plan = {}
    for r in range(repeats):
        order = trees if r % 2 == 0 else trees[::-1]
        say(f"round {r + 1} of {repeats}")
        for tree in order:
            note("optcal --version", tree, run(tree, ["--version"]).seconds)
            note("optcal --help", tree, run(tree, ["--help"]).seconds)
            note("import floor (numpy, scipy.optimize, pinocchio)", tree,
                 run(tree, ["-c", "import numpy, scipy.optimize, pinocchio"], program="python").seconds)
            plain = run(tree, [*cal, "--out", out_dir(tree, "cal")]).seconds
            note("calibrate (whole process)", tree, plain)
            report = run(tree, [*cal, "--out", out_dir(tree, "cal_report"), "--report"]).seconds
            note("report (calibrate --report - calibrate)", tree, report - plain)
            score = ["score", "--setup", "examples/setup.toml", "--data", "examples/plan.csv"]
            note("score of a 30-pose plan", tree, run(tree, [*score, "--out", out_dir(tree, "score")]).seconds)
            if tree.name in compare_plan:  # the comparison plan asked for where it is no longer the default
                note("score with the comparison plan (old: its default)", tree,
                     run(tree, [*score, *compare_plan[tree.name], "--out", out_dir(tree, "score_plan")]).seconds)
            p = run(tree, ["plan", "--setup", "examples/setup.toml", "--poses", "30", "--no-session", "--out", out_dir(tree, "plan_ns")])
            note("plan --no-session", tree, p.seconds)
            for stage in ("pool and feasibility", "selection", "bound", "baselines"):
                note(f"  plan stage: {stage}", tree, _stage(p.stdout, stage))
            if session:
                p = run(tree, ["plan", "--setup", "examples/setup.toml", "--poses", "30", "--out", out_dir(tree, "plan")])
                note("plan --poses 30 (with session)", tree, p.seconds)
                note("  plan stage: session", tree, _stage(p.stdout, "session"))
                p = run(tree, ["plan", "--setup", "examples/setup.toml", "--poses", "30", "--out", out_dir(tree, "plan_user")],
                        blas_pinned=False)
                note("plan --poses 30, no BLAS thread count set", tree, p.seconds)
            d = run(tree, ["demo", "--out", out_dir(tree, "demo")])
            note("demo", tree, d.seconds)
            for stage in ("plan", "score the plan", "report"):
                note(f"  demo stage: {stage}" if stage != "report" else "report stage of the demo", tree,
                     _stage(d.stdout.split("-- time per stage --")[-1], stage))
    return {row: {name: statistics.median(v) for name, v in per.items()} for row, per in out.items()}


def _large(trees: list[Tree], say) -> dict[str, dict[str, float]]:
    """``calibrate`` of 1e6 measured rows in each tree: seconds and peak RSS [MB]."""
    data = WORK / "measurements_1e6.csv"
    if not data.exists():
        say("simulating 1e6 measured rows (once)")
        code = (
            "import numpy as np; import optcal.app as jobs; from optcal.files.measurement_file import write_pose_list\n"
            "s = jobs.load_setup('examples/setup.toml'); c = s.chain\n"
            "q = np.random.default_rng(0).uniform(c.lower_rad, c.upper_rad, size=(10**6, c.n_joints))\n"
            f"p = write_pose_list({str(WORK / 'plan_1e6.csv')!r}, c.joint_names, q)\n"
            f"jobs.simulate('examples/setup.toml', p, truth='examples/truth.toml', seed=1).write({str(data)!r})\n"
        )
        subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), check=True)
    out: dict[str, dict[str, float]] = {}
    for tree in trees:
        say(f"1e6 rows: {tree.name}")
        r = run(tree, ["calibrate", "--setup", "examples/setup.toml", "--data", str(data), "--out", str(WORK / "runs" / "large")])
        out.setdefault("calibrate 1e6 rows", {})[tree.name] = r.seconds
        out.setdefault("calibrate 1e6 rows, peak RSS [MB]", {})[tree.name] = r.peak_mb
    return out


def _tests(trees: list[Tree], say) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for tree in trees:
        say(f"the README's test command: {tree.name}")
        t = time.perf_counter()
        subprocess.run([str(tree.bin / "python"), "-m", "pytest", "-q"], cwd=tree.root, env=_env(), capture_output=True)
        out.setdefault("README test command", {})[tree.name] = time.perf_counter() - t
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default=BASE, help=f"the commit to compare with (default {BASE})")
    ap.add_argument("--repeats", type=int, default=3, help="runs per row and tree; the median is printed (default 3)")
    ap.add_argument("--no-session-row", action="store_true", help="leave out `plan` with the session (issue 24's)")
    ap.add_argument("--large", action="store_true", help="also calibrate 1e6 measured rows (minutes)")
    ap.add_argument("--tests", action="store_true", help="also run the README's test command in each tree (minutes)")
    ap.add_argument("--extra-only", action="store_true", help="only the rows of --large and --tests")
    args = ap.parse_args(argv)

    def say(text: str) -> None:
        print(f"  .. {text}", file=sys.stderr, flush=True)

    base = base_tree(args.base)
    new = Tree("this tree", ROOT, Path(sys.executable).parent)
    trees = [base, new]
    load_before = os.getloadavg()
    for tree in trees:  # bytecode cached and the font cache built before anything is timed
        run(tree, ["--version"])
        run(tree, ["calibrate", "--setup", "examples/setup.toml", "--data", "examples/measurements.csv",
                   "--out", str(WORK / "runs" / "warm"), "--report"])
    rows = {} if args.extra_only else _rows(trees, args.repeats, say, session=not args.no_session_row)
    if args.large:
        rows.update(_large(trees, say))
    if args.tests:
        rows.update(_tests(trees, say))
    load_after = os.getloadavg()
    print(f"load average before {load_before[0]:.2f} / {load_before[1]:.2f}, after {load_after[0]:.2f} / {load_after[1]:.2f} "
          f"(1 / 5 min); {os.cpu_count()} CPUs; median of {args.repeats} runs, interleaved")
    print(f"{'what a user waits for [s]':<52} {'old':>8} {'new':>8} {'old/new':>8}  goal")
    for row, per in rows.items():
        old, now = per.get(base.name), per.get(new.name)
        ratio = f"{old / now:8.2f}" if old is not None and now else f"{'':>8}"
        cell = lambda v: f"{v:8.2f}" if v is not None else f"{'-':>8}"  # noqa: E731
        print(f"{row:<52} {cell(old)} {cell(now)} {ratio}  {GOALS.get(row, '')}")


if __name__ == "__main__":
    main()
