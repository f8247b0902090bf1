"""The README's test command, a base commit's tests against this checkout's, cold and warm, in one run.

Runs ``python -m pytest -q`` (the README's command: two workers, ``slow`` deselected) in a
temporary git worktree of ``--base`` (``old``) and in this checkout (``new``), alternating,
``--repeats`` times each: first with ``--cache-clear`` (``cold``: nothing kept from an earlier
run, as on a fresh clone), then again (``warm``: pytest's cache as the cold run left it; the
fixtures of tests/fixture_cache.py kept). ``--select`` narrows both to the given test files.
Prints each run's wall time, its CPU time (user + system of pytest and everything it started:
steadier than the wall time on a shared machine), the tests passed, the medians and the ratios,
and the load average.

Both trees import their own ``optcal/`` (``PYTHONPATH``) and ``optcal.planners`` / ``optcal.reports``
(``scripts/output_identity.TREE_FOLDERS``); a test's own subprocesses import this checkout's planner
and reports, so the comparison is fair only where the two trees' library folders are the same: the
script says so when they differ.

Run: ``.venv/bin/python benchmarks/test_suite.py [--base bf1f16d] [--repeats 1] [--select tests/test_x.py ...]``
(a whole run of both trees, cold and warm, takes 4 times the suite: about 15 min on 2 quiet cores).
"""

from __future__ import annotations

import argparse
import os
import re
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

_PYTEST = TREE_FOLDERS + "import pytest\nsys.exit(pytest.main(sys.argv[1:]))\n"
LIBRARY = ("optcal", "planners", "reports", "examples", "pyproject.toml")


def _run(tree: Path, args: list[str]) -> tuple[float, float, str]:
    """(wall s, CPU s of pytest and its children, the summary line) of one run in ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _PYTEST, str(tree), "-q", *args], cwd=tree, env=env,
                          capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    lines = [ln for ln in done.stdout.splitlines() if re.search(r"\d+ (passed|failed)", ln)]
    summary = lines[-1].strip("= ") if lines else f"exit {done.returncode}: {done.stdout[-300:]}{done.stderr[-300:]}"
    return wall, cpu, summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="bf1f16d", help="the commit to compare with (default: main before this work)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--select", nargs="*", default=[], help="test files (both trees); default: the whole suite")
    args = parser.parse_args(argv)
    changed = subprocess.run(["git", "diff", "--stat", args.base, "--", *LIBRARY], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.strip()
    if changed:
        print(f"note: the library differs from {args.base} (the tests' subprocesses use this checkout's):\n{changed}")
    figures: dict[tuple[str, str], list[tuple[float, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), args.base], cwd=ROOT, check=True)
        try:
            for _ in range(args.repeats):  # interleaved: the machine's load falls on both alike
                for state in ("cold", "warm"):
                    for name, tree in (("old", base), ("new", ROOT)):
                        extra = ["--cache-clear"] if state == "cold" else []
                        wall, cpu, summary = _run(tree, [*extra, *args.select])
                        figures.setdefault((name, state), []).append((wall, cpu))
                        print(f"{state} {name}: {wall:7.1f} s wall, {cpu:7.1f} s CPU; {summary}; "
                              f"load {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    print(f"medians of {args.repeats} (old: {args.base}, new: this checkout):")
    for state in ("cold", "warm"):
        (ow, oc), (nw, nc) = ((statistics.median(w for w, _ in figures[(n, state)]),
                               statistics.median(c for _, c in figures[(n, state)])) for n in ("old", "new"))
        print(f"  {state}: wall {ow:.1f} -> {nw:.1f} s ({ow / nw:.2f}x), CPU {oc:.1f} -> {nc:.1f} s ({oc / nc:.2f}x)")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
