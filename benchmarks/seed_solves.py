"""Benchmark of many small ``lm`` solves (the 1000-seed statistics test's loop), this tree against a base commit.

The loop of ``tests/test_statistics.py``: four noise levels, 250 seeds each, 48 poses, each
problem solved by :func:`optcal.solvers.solve_lm` from the truth (identifiability precomputed,
problems built before the clock starts). It runs in a fresh process per tree, optcal from
that tree: this checkout (``new``) and a git worktree of ``--base`` (``old``, default
``249661a``, main before issue 28's solver work), alternating over ``--repeats`` (the
minimum printed), with whether the two gave the same estimates, stds, covariances and
residuals bit for bit. Issue 28: ``finish_result`` evaluated ``pose_errors`` at the solution
three to four more times, about a third of each small solve.

Run: ``.venv/bin/python benchmarks/seed_solves.py [--base REF] [--repeats 3] [--seeds 250]``
(pin BLAS threads: ``OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import hashlib, json, sys, time
tree = sys.argv[1]
sys.path.insert(0, tree)
import numpy as np
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.solvers import solve_lm
from optcal.synthetic.simulation import simulate_measurements
sys.path.insert(0, sys.argv[3])  # tests.helpers of this checkout (the same in both trees)
from tests.helpers import datum_truth, leg_setup, random_poses, truth_away, truth_vector
work = []
for level, sigma_mm in enumerate((0.1, 0.25, 0.5, 1.0)):
    setup = leg_setup(noise={"position_mm": sigma_mm, "orientation_deg": sigma_mm / 15.0})
    poses = random_poses(setup, 48, seed=100 + level)
    truth = truth_away(setup, mm=5.0, deg=1.0, seed=level)
    x_true = truth_vector(setup, *datum_truth(setup, truth))
    ident = analyse_identifiability(build_problem(setup, poses))
    for seed in range(int(sys.argv[2])):
        work.append((build_problem(setup, simulate_measurements(setup, poses, truth, seed=1000 * level + seed)), ident, x_true))
digest = hashlib.sha1()
t0, c0 = time.perf_counter(), time.process_time()
for problem, ident, x_true in work:
    r = solve_lm(problem, ident, x0=x_true)
    for v in (r.x, r.std, r.covariance, r.after.position_mm, r.before.position_mm, r.outliers.statistic,
              [r.chi2_per_dof, r.noise_position_mm, r.solver.final_step_over_std, r.solver.n_evaluations]):
        digest.update(np.asarray(v, dtype=float).tobytes())
seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
import optcal
print(json.dumps({"seconds": seconds, "cpu": cpu, "solves": len(work), "digest": digest.hexdigest(), "optcal": optcal.__file__}))
"""


def run_in_tree(child: str, tree: Path, *args: str) -> dict:
    """The JSON line a benchmark ``child`` program prints, run in a fresh process with optcal from
    ``tree`` (its first argument; then ``args``; BLAS threads pinned)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", child, str(tree), *args], capture_output=True, text=True, env=env, cwd=tree, check=True
    )
    run = json.loads(done.stdout.strip().splitlines()[-1])
    if not run["optcal"].startswith(str(tree)):
        raise RuntimeError(f"the child imported {run['optcal']}, not the tree {tree}")
    return run


def old_and_new(child: str, base_ref: str, repeats: int, *args: str) -> dict[str, list[dict]]:
    """``child``'s runs (:func:`run_in_tree`) for a git worktree of ``base_ref`` (``old``) and this
    checkout (``new``), alternating over ``repeats`` (the order flipped each round)."""
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), base_ref], cwd=ROOT, check=True)
        try:
            trees = {"old": base, "new": ROOT}
            runs: dict[str, list[dict]] = {"old": [], "new": []}
            for k in range(repeats):
                for name in ("old", "new") if k % 2 == 0 else ("new", "old"):
                    runs[name].append(run_in_tree(child, trees[name], *args))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=False)
    return runs


def old_new_parser(doc: str, base: str, repeats: int) -> argparse.ArgumentParser:
    """A benchmark's command line with ``--base`` and ``--repeats`` (:func:`old_and_new`)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--base", default=base, help="the commit to compare with")
    ap.add_argument("--repeats", type=int, default=repeats, help="runs per tree (alternating; the fastest printed)")
    return ap


def fastest(runs: dict[str, list[dict]]) -> tuple[dict[str, dict], bool]:
    """Each tree's run of least CPU time, and whether every run's ``digest`` is the same."""
    best = {name: min(rs, key=lambda r: r["cpu"]) for name, rs in runs.items()}
    return best, len({r["digest"] for rs in runs.values() for r in rs}) == 1


def print_ratio(best: dict[str, dict], same: bool, note: str = "") -> None:
    """The last lines: old / new in CPU time, whether the results are bit-identical, the load."""
    print(f"old / new (cpu): {best['old']['cpu'] / best['new']['cpu']:.2f}; results "
          f"{'bit-identical' if same else 'DIFFER'}{note}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


def main(argv=None) -> None:
    ap = old_new_parser(__doc__, "249661a", 3)
    ap.add_argument("--seeds", type=int, default=250, help="seeds per noise level")
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    best, same = fastest(old_and_new(_CHILD, args.base, args.repeats, str(args.seeds), str(ROOT)))
    n = best["new"]["solves"]
    print(f"{n} solves   {'wall s':>8} {'cpu s':>8} {'ms/solve (cpu)':>15}")
    for name, r in best.items():
        print(f"{name:>10} {r['seconds']:>8.2f} {r['cpu']:>8.2f} {1000 * r['cpu'] / n:>15.2f}")
    print_ratio(best, same, f" (sha1 {hashlib.sha1(best['new']['digest'].encode()).hexdigest()[:8]})")


if __name__ == "__main__":
    main()
