"""Predicted against empirical precision: a Monte Carlo of 2000 sessions of the example plan.

Prints, per determined parameter, the predicted std (noise model, Cramér-Rao),
the empirical std and RMSE of 2000 simulated sessions calibrated with lm, and
their ratio; and the time of a full `score` of the plan.

Run: ``.venv/bin/python benchmarks/score.py [runs]``

With ``--against REF [--repeats 5]`` (issue 28) instead: the whole ``optcal score`` of
``examples/plan.csv`` (this tree's also with ``--compare-plan``, the old tree's plain score, which
always planned the comparison design) and ``optcal plan --poses 30 --no-session`` as a user runs them, in fresh
processes of this tree and of a git worktree of REF (its own ``planners/`` and ``reports/``, as
scripts/output_identity.py runs them), alternating (old first, then new first, ...), with one
BLAS thread and ``OPTCAL_CACHE=off`` (computed, not read back), and again reading the designs an
earlier run of the same tree stored on disk (each tree its own folder, filled before the timed
runs); per command the median wall time and the median CPU time of the process, old, new and
old / new (CPU: the process and its forked workers), the load average, and whether both trees
wrote the same files byte for byte.
"""

from __future__ import annotations

import argparse
import filecmp
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.files.measurement_file import read_poses  # noqa: E402
from optcal.files.setup_file import read_setup_file  # noqa: E402
from optcal.identification.problem_from_setup import build_problem  # noqa: E402
from optcal.planners.scoring.dataset_score import score_dataset  # noqa: E402
from optcal.synthetic.monte_carlo import monte_carlo  # noqa: E402


def main(n_runs: int = 2000) -> None:
    setup = read_setup_file(ROOT / "examples" / "setup.toml")
    poses = read_poses(ROOT / "examples" / "plan.csv", setup.chain.joint_names)
    t = time.perf_counter()
    mc = monte_carlo(build_problem(setup, poses), n_runs, seed=1)
    dt = time.perf_counter() - t
    print(
        f"== Monte Carlo: {n_runs} sessions of examples/plan.csv ({poses.n_poses} poses), {dt:.1f} s,"
        f" {mc.n_converged} converged =="
    )
    print(f"{'parameter':<12} {'unit':<4} {'predicted':>10} {'empirical':>10} {'RMSE':>10} {'ratio':>7}")
    doc = mc.to_json()["parameters"]
    for name, row in doc.items():
        unit = setup.parameters[setup.parameters.index(name)].unit
        print(
            f"{name:<12} {unit:<4} {row['predicted_std']:10.5f} {row['empirical_std']:10.5f} {row['rmse']:10.5f}"
            f" {row['ratio']:7.3f}"
        )
    t = time.perf_counter()
    score_dataset(setup, poses, add=5)
    print(f"score of the plan with --add 5 (pool 20000): {time.perf_counter() - t:.1f} s")


_SCORE = "score --setup examples/setup.toml --data examples/plan.csv --out {o}"
_PLAN = "plan --setup examples/setup.toml --poses 30 --no-session --out {o}"
# name -> (the old tree's command, this tree's): since issue 28's round 3 the score compares with the
# certified bound only unless --compare-plan (the old score always planned the comparison design)
COMMANDS = {
    "score of examples/plan.csv": (_SCORE, _SCORE),
    "  new with --compare-plan": (_SCORE, _SCORE + " --compare-plan"),
    "plan --poses 30 --no-session": (_PLAN, _PLAN),
}


def _command(tree: Path, cmd: str, out: Path, store: Path | None = None) -> tuple[float, float, float]:
    """(wall, CPU) seconds of one ``optcal`` command run from ``tree``; with ``store``, the designs
    stored on disk there (planners/design/design_store.py), else computed (``OPTCAL_CACHE=off``)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    from output_identity import TREE_FOLDERS

    program = TREE_FOLDERS + 'sys.argv[0] = "optcal"\nrunpy.run_module("optcal", run_name="__main__", alter_sys=True)\n'
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "OPTCAL_CACHE": "off"}
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's interpreter caches bytecode (the base tree's too): measure that
    if store is not None:
        env.update(OPTCAL_CACHE="on", OPTCAL_CACHE_DIR=str(store))
    shutil.rmtree(out, ignore_errors=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", program, str(tree), *cmd.format(o=out).split()], cwd=tree, env=env,
                   check=True, capture_output=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), os.getloadavg()[0]


def _same_files(a: Path, b: Path) -> bool:
    names = sorted(p.name for p in a.iterdir())
    return names == sorted(p.name for p in b.iterdir()) and all(filecmp.cmp(a / n, b / n, shallow=False) for n in names)


def against(ref: str, repeats: int) -> None:
    """The two commands, this tree against a worktree of ``ref`` (see the module docstring)."""
    work = ROOT / "benchmarks" / "out" / "score_against"
    base = work / "base"
    if base.exists():
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    work.mkdir(parents=True, exist_ok=True)
    subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), ref], cwd=ROOT, check=True)
    load = os.getloadavg()[0]
    runs: dict[tuple[str, str], list[tuple[float, float, float]]] = {}
    same: dict[str, bool] = {}
    trees = {"old": base, "new": ROOT}
    stores = {tree: work / f"store_{tree}" for tree in trees}
    try:
        for tree, store in stores.items():  # what an earlier plan leaves for a score (and a re-run)
            shutil.rmtree(store, ignore_errors=True)
            for j, cmds in enumerate(COMMANDS.values()):
                _command(trees[tree], cmds[tree == "new"], work / f"{tree}_{j}", store)
        for i in range(repeats):
            for j, (name, cmds) in enumerate(COMMANDS.items()):
                for tree in (("old", "new") if i % 2 == 0 else ("new", "old")):
                    out, cmd = work / f"{tree}_{j}", cmds[tree == "new"]
                    runs.setdefault((name, tree), []).append(_command(trees[tree], cmd, out))
                    runs.setdefault((name, f"{tree} stored"), []).append(_command(trees[tree], cmd, out, stores[tree]))
                same[name] = _same_files(work / f"old_{j}", work / f"new_{j}")
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    print(f"== whole commands: {ref} (old) against this tree (new), OPTCAL_CACHE=off, median of {repeats} ==")
    print(f"load average {load:.2f} before, {os.getloadavg()[0]:.2f} after")
    print("wall and CPU (the process and its forked workers): medians; min wall in brackets; load: the 1-min average")
    print(f"{'command':<30} {'old wall':>13} {'new wall':>13} {'ratio':>6} {'old CPU':>8} {'new CPU':>8} {'ratio':>6}"
          f" {'load':>5} {'same files':>10}")
    for name in COMMANDS:
        for label, suffix in ((name, ""), ("    designs stored on disk", " stored")):
            old_runs, new_runs = runs[(name, "old" + suffix)], runs[(name, "new" + suffix)]
            old = [statistics.median(v) for v in zip(*old_runs, strict=True)]
            new = [statistics.median(v) for v in zip(*new_runs, strict=True)]
            lo_old, lo_new = min(r[0] for r in old_runs), min(r[0] for r in new_runs)
            print(f"{label:<30} {old[0]:5.2f} ({lo_old:4.2f}) {new[0]:5.2f} ({lo_new:4.2f}) {old[0] / new[0]:6.2f}"
                  f" {old[1]:8.2f} {new[1]:8.2f} {old[1] / new[1]:6.2f} {(old[2] + new[2]) / 2:5.2f}"
                  f" {('yes' if same[name] else 'NO') if not suffix else '':>10}")
    print("same files: the last run's files of both trees byte for byte (the score without --compare-plan and the plan")
    print("differ by design since issue 28's tolerance and score changes: see the issue's note)")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1].startswith("--"):
        parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        parser.add_argument("--against", metavar="REF", required=True, help="time both commands against this commit")
        parser.add_argument("--repeats", type=int, default=5)
        args = parser.parse_args()
        against(args.against, args.repeats)
    else:
        main(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)
