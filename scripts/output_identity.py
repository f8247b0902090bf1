"""Are the outputs of the README's jobs on the examples byte-identical to those of another commit?

    .venv/bin/python scripts/output_identity.py BASE_REF [--keep DIR]

Checks out BASE_REF in a temporary git worktree, runs the same commands (plan, plan --check, score,
calibrate with both solvers, next, simulate, demo) with this checkout's virtualenv on both trees
(each tree's own ``optcal/``, ``planners/`` and ``reports/``), and compares every file they write byte by byte. Only
wall-clock timings (``12.49 s``) and the output folder's own path are masked, in the printed text
and the HTML report; every data file (CSV, JSON, YAML, URDF) must match exactly. Exit 1 on a
difference (each one listed), 0 when identical. Used for refactors (issue 23) and the speed work
(issue 28), where outputs must not change.
"""

from __future__ import annotations

import argparse
import filecmp
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = [
    ("plan", "plan --setup examples/setup.toml --poses 30 --out {o}/plan --sweep 10:80"),
    ("check", "plan --setup examples/setup.toml --check examples/plan.csv --out {o}/check"),
    ("score", "score --setup examples/setup.toml --data examples/measurements.csv --out {o}/score --add 5 --monte-carlo 200"),
    ("cal", "calibrate --setup examples/setup.toml --data examples/measurements.csv --out {o}/cal"),
    ("cal2", "calibrate --setup examples/setup.toml --data examples/measurements.csv --method two-step --out {o}/cal2"),
    ("next", "next --setup examples/setup.toml --data examples/measurements.csv --out {o}/next --poses 3"),
    ("sim", "simulate --setup examples/setup.toml --plan examples/plan.csv --truth examples/truth.toml --seed 3 --out {o}/sim.csv"),
    ("demo", "demo --out {o}/demo"),
]
# with the padding before it: a timing that gains a digit (9.9 s -> 10.1 s) shifts its column
_TIMING = re.compile(r" *\d+(\.\d+)? s\b")
# Runs ``python -m optcal`` from the tree given first: ``optcal`` from it (PYTHONPATH), and
# ``optcal.planners`` / ``optcal.reports`` from its own planners/ and reports/ folders, which the
# editable install would otherwise take from this checkout whatever PYTHONPATH says.
TREE_FOLDERS = """
import importlib.util, runpy, sys
tree = sys.argv.pop(1)
class TreeFolders:
    def find_spec(self, name, path=None, target=None):
        folder = {"optcal.planners": "planners", "optcal.reports": "reports"}.get(name)
        if folder is None:
            return None
        init = f"{tree}/{folder}/__init__.py"
        return importlib.util.spec_from_file_location(name, init, submodule_search_locations=[f"{tree}/{folder}"])
sys.meta_path.insert(0, TreeFolders())
"""
"""The start of a ``python -c`` program run on the tree given first (its ``optcal.planners`` and
``optcal.reports``); benchmarks/chaining.py runs its own code after it."""
_FROM_TREE = TREE_FOLDERS + """
sys.argv[0] = "optcal"
runpy.run_module("optcal", run_name="__main__", alter_sys=True)
"""
_MASKED = (".stdout", ".html")


def run_all(tree: Path, out: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    out.mkdir(parents=True)
    for name, cmd in COMMANDS:
        args = [sys.executable, "-c", _FROM_TREE, str(tree), *cmd.format(o=out).split()]
        done = subprocess.run(args, cwd=tree, env=env, capture_output=True, text=True)
        (out / f"{name}.stdout").write_text(f"exit {done.returncode}\n{done.stdout}{done.stderr}", encoding="utf-8")


def _masked(path: Path, root: Path) -> str:
    text = path.read_text(encoding="utf-8").replace(str(root), "OUT")
    return _TIMING.sub(" T s", text)


def differences(a: Path, b: Path) -> list[str]:
    files_a = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
    out = [f"only in base: {p}" for p in sorted(files_a - files_b)]
    out += [f"only in this checkout: {p}" for p in sorted(files_b - files_a)]
    for rel in sorted(files_a & files_b):
        if rel.suffix in _MASKED:
            if _masked(a / rel, a) != _masked(b / rel, b):
                out.append(f"differs (timings masked): {rel}")
        elif not filecmp.cmp(a / rel, b / rel, shallow=False):
            out.append(f"differs: {rel}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", help="the commit to compare with (e.g. main~3)")
    parser.add_argument("--keep", type=Path, help="write both output sets here (default: a temporary folder)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        base_tree = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base_tree), args.base], cwd=ROOT, check=True)
        try:
            run_all(base_tree, work / "base_out")
            run_all(ROOT, work / "this_out")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT, check=True)
        diff = differences(work / "base_out", work / "this_out")
    n = sum(1 for _ in COMMANDS)
    print("\n".join(diff) if diff else f"identical: every file of {n} commands (timings masked in text)")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
