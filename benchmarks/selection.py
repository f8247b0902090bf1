"""Benchmark of pose selection: greedy, exchange and the certified D-optimal bound, 1e3..1e5 candidates.

Synthetic pools shaped like calibration Jacobians: each candidate's block
(6 x 18) is a fixed random linear map of smooth trigonometric features of six
random joint angles, with column scales spread over three decades (mixed units,
as m and rad columns are). Prints, per pool size N (k = 30 poses):
- wall time of greedy (D), of exchange started from greedy, of the bound, of
  the relaxation's 16 exchange-polished roundings;
- the bound's kind and status;
- D-efficiency against the bound of greedy, greedy + exchange, + rounding and the random
  baseline (mean and best of 5 random designs), measured in the same run.

With ``--against REF`` (issue 28) instead: the stages of the example setup's plan (the
candidate pool of 20000 and its feasibility, the information blocks, greedy, exchange, the
certified bound for 30 poses, the relaxation's roundings, the paper recipe's looser bound for
28 poses, and the import of the planner's design modules), timed in fresh processes of this
tree and of a git worktree of REF, alternating (old first, then new first, ...), each figure
the median of ``--repeats`` in CPU seconds of the process (one BLAS thread: its compute, less
hostage to other users' load than wall time); printed as old, new (computed: ``OPTCAL_CACHE=off``) and old / new,
and this tree again reading the designs an earlier process stored on disk
(planners/design/design_store.py), with whether every run picked the same poses and certified
the same bound (bit for bit).

With ``--cores`` instead: the example plan's selection and bounds on one core against two (the
bounds in a forked worker beside greedy and exchange), interleaved in one process.

Run: ``.venv/bin/python benchmarks/selection.py [--against REF | --cores] [--repeats 5]``
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.planners.design.design_bound import d_efficiency, d_optimal_bound  # noqa: E402
from optcal.planners.design.design_criteria import criterion_value, information_matrix  # noqa: E402
from optcal.planners.design.fedorov_exchange import exchange  # noqa: E402
from optcal.planners.design.greedy_design import greedy, random_design  # noqa: E402
from optcal.planners.design.relaxation_rounding import round_relaxation  # noqa: E402

M, R, K = 18, 6, 30


def synthetic_pool(n: int, seed: int = 0) -> np.ndarray:
    """Blocks (n, 6, 18): smooth in 6 joint angles, columns scaled over 1e-2..1e1."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, size=(n, 6))
    features = np.concatenate(
        [np.cos(q), np.sin(q), np.cos(2 * q + 0.3), np.sin(q[:, ::-1] + q), np.ones((n, 1))], axis=1
    )
    C = rng.standard_normal((R * M, features.shape[1]))
    return (features @ C.T).reshape(n, R, M) * np.geomspace(0.01, 10.0, M)


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main() -> None:
    print(f"== pose selection, m = {M}, r = {R}, k = {K} (D criterion; efficiencies against the bound) ==")
    for n in (1_000, 10_000, 100_000):
        A = synthetic_pool(n)

        def logdet(design, A=A):
            return criterion_value(information_matrix(A, design), "D", len(design))

        g, t_greedy = timed(lambda A=A: greedy(A, K))
        x, t_exchange = timed(lambda A=A, g=g: exchange(A, g))
        bound = d_optimal_bound(A, K)
        xr, t_round = timed(lambda A=A, x=x, w=bound.weights: round_relaxation(A, w, x))
        eff_random = [d_efficiency(logdet(random_design(n, K, seed)), bound, M) for seed in range(5)]
        print(f"N = {n:>7d}")
        print(
            f"  greedy {t_greedy:6.2f} s   exchange {t_exchange:6.2f} s ({int((x != g).sum())} poses swapped)"
            f"   bound {bound.seconds:6.2f} s: {bound.kind}, {bound.status}, gap {bound.gap:.1e}"
            f"   rounding {t_round:6.2f} s"
        )
        print(
            f"  D-efficiency: greedy {d_efficiency(logdet(g), bound, M):.4f}"
            f"   greedy+exchange {d_efficiency(logdet(x), bound, M):.4f}"
            f"   +rounding {d_efficiency(logdet(xr), bound, M):.4f}"
            f"   random mean {np.mean(eff_random):.4f} (best of 5 {max(eff_random):.4f})"
        )
        if n == 1_000:
            fw = d_optimal_bound(A, K, method="frank-wolfe")
            print(
                f"  cross-check: Frank-Wolfe bound {fw.logdet_upper:.6f} in {fw.seconds:.2f} s"
                f" vs conic {bound.logdet_upper:.6f} (difference {fw.logdet_upper - bound.logdet_upper:+.1e})"
            )


# One tree's stages, run by a fresh interpreter: ``optcal`` from the tree given first (PYTHONPATH) and
# its planners/ folder for ``optcal.planners`` (the editable install would take this checkout's).
_STAGES = """
import importlib.util, json, sys, time
tree = sys.argv[1]
class TreeFolders:
    def find_spec(self, name, path=None, target=None):
        if name != "optcal.planners":
            return None
        init = f"{tree}/planners/__init__.py"
        return importlib.util.spec_from_file_location(name, init, submodule_search_locations=[f"{tree}/planners"])
sys.meta_path.insert(0, TreeFolders())
t = {}
c = time.process_time()
from optcal.files.setup_file import read_setup_file
from optcal.identification.design_information import design_information
from optcal.planners.design.design_bound import d_optimal_bound
from optcal.planners.design.fedorov_exchange import exchange
from optcal.planners.design.greedy_design import greedy
from optcal.planners.design.relaxation_rounding import round_relaxation
from optcal.planners.plan.plan_design import design_problem
from optcal.planners.pool.feasible_pool import feasible_pool
t["import of the planner"] = time.process_time() - c
setup = read_setup_file(f"{tree}/examples/setup.toml")
def timed(name, fn):
    c = time.process_time()
    out = fn()
    t[name] = time.process_time() - c
    return out
pool = timed("pool and feasibility", lambda: feasible_pool(setup, 20000, 0))
info = timed("information blocks", lambda: design_information(design_problem(setup, pool.q_rad)))
A, F0 = info.blocks, info.F0
g = timed("greedy", lambda: greedy(A, 30, F0=F0))
x = timed("exchange", lambda: exchange(A, g, F0=F0))
b = timed("bound (30 poses)", lambda: d_optimal_bound(A, 30, F0=F0))
r = timed("roundings (32)", lambda: round_relaxation(A, b.weights, x, F0=F0))
b28 = timed("bound (28 poses, gap 1e-3)", lambda: d_optimal_bound(A, 28, F0=F0, gap_tol=1e-3))
print(json.dumps({"t": t, "result": [g.tolist(), x.tolist(), r.tolist(), b.weights.tolist(), b.logdet_upper,
                  b.relaxed_logdet, b.gap, b28.logdet_upper, b28.gap]}))
"""


def _stages(tree: Path, store: Path | None = None) -> dict:
    """One tree's stages; with ``store``, the designs stored on disk there (planners/design/design_store.py),
    else computed (``OPTCAL_CACHE=off``)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    env.update({"OPTCAL_CACHE": "on", "OPTCAL_CACHE_DIR": str(store)} if store else {"OPTCAL_CACHE": "off"})
    done = subprocess.run(
        [sys.executable, "-c", _STAGES, str(tree)], cwd=tree, env=env, capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout.splitlines()[-1])


def against(ref: str, repeats: int) -> None:
    """The example plan's stages, this tree against a worktree of ``ref`` (see the module docstring)."""
    base = ROOT / "benchmarks" / "out" / "selection_base"
    if base.exists():
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), ref], cwd=ROOT, check=True)
    try:
        runs: dict[str, list[dict]] = {"old": [], "new": [], "stored": []}
        load = os.getloadavg()[0]
        store = ROOT / "benchmarks" / "out" / "selection_store"
        shutil.rmtree(store, ignore_errors=True)
        _stages(ROOT, store)  # fills the store: what a plan leaves for the next plan or score
        for i in range(repeats):
            for name in ("old", "new", "stored") if i % 2 == 0 else ("stored", "new", "old"):
                runs[name].append(_stages(base if name == "old" else ROOT, store if name == "stored" else None))
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    print(f"== the example plan's stages (20000 candidates, 30 poses): {ref} against this tree, median of {repeats} ==")
    print(f"load average {load:.2f} before, {os.getloadavg()[0]:.2f} after")
    print("(new: computed, OPTCAL_CACHE=off; stored: the same tree reading what an earlier process stored)")
    print(f"{'stage (CPU s)':<28} {'old s':>8} {'new s':>8} {'old/new':>8} {'stored s':>9}")
    total = {"old": 0.0, "new": 0.0, "stored": 0.0}
    for stage in runs["old"][0]["t"]:
        t = {name: statistics.median(r["t"][stage] for r in runs[name]) for name in total}
        for name in total:
            total[name] += t[name]
        print(f"{stage:<28} {t['old']:8.3f} {t['new']:8.3f} {t['old'] / t['new']:8.2f} {t['stored']:9.3f}")
    print(
        f"{'all of them':<28} {total['old']:8.3f} {total['new']:8.3f} {total['old'] / total['new']:8.2f}"
        f" {total['stored']:9.3f}"
    )
    same = all(r["result"] == runs["old"][0]["result"] for r in runs["old"] + runs["new"] + runs["stored"])
    print("designs and bounds bit-identical in both trees:", "yes" if same else "NO")


def cores(repeats: int) -> None:
    """The example plan's selection and bound (``optimised_design`` with the paper recipe's bound started
    beside it, as ``plan_session`` runs them) on one core against two (forked workers), interleaved
    in this process: wall, CPU of this process and of its workers, and whether the results are identical."""
    import resource

    from optcal import forked_calls
    from optcal.files.setup_file import read_setup_file
    from optcal.identification.design_information import design_information
    from optcal.planners.design import design_memo
    from optcal.planners.design.design_bound import d_optimal_bound
    from optcal.planners.plan.plan_design import design_problem, optimised_design
    from optcal.planners.pool.feasible_pool import feasible_pool

    setup = read_setup_file(ROOT / "examples" / "setup.toml")
    pool = feasible_pool(setup, 20000, 0)
    info = design_information(design_problem(setup, pool.q_rad))
    runs: dict[int, list[tuple[float, float, float]]] = {1: [], 2: []}
    results: dict[int, list[tuple[list[int], float, float]]] = {1: [], 2: []}
    for i in range(repeats):
        for n in (1, 2) if i % 2 == 0 else (2, 1):
            forked_calls.available_cores = lambda n=n: n  # type: ignore[assignment]
            design_memo.clear()
            before, c0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.process_time(), time.perf_counter()
            with design_memo.Started() as started:
                started.add({"recipe": (d_optimal_bound, (info.blocks, 28), {"F0": info.F0})})
                picked, bound = optimised_design(info.blocks, 30, info.F0, started=started)
                recipe = started.value("recipe")
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            runs[n].append((wall, cpu, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)))
            results[n].append((picked.tolist(), bound.logdet_upper, recipe.logdet_upper))
    print(f"== the example plan's selection, bound and recipe bound: 1 core against 2, median of {repeats} ==")
    print(f"load average {os.getloadavg()[0]:.2f}")
    print(f"{'cores':<6} {'wall':>7} {'min wall':>9} {'CPU here':>9} {'CPU workers':>12}")
    for n in (1, 2):
        med = [statistics.median(v) for v in zip(*runs[n], strict=True)]
        print(f"{n:<6} {med[0]:7.3f} {min(r[0] for r in runs[n]):9.3f} {med[1]:9.3f} {med[2]:12.3f}")
    same = all(r == results[1][0] for r in results[1] + results[2])
    print("designs and bounds bit-identical on 1 and 2 cores:", "yes" if same else "NO")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", metavar="REF", help="time the example plan's stages against this commit")
    parser.add_argument("--cores", action="store_true", help="the example's selection on one core against two")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if args.against:
        against(args.against, args.repeats)
    elif args.cores:
        cores(args.repeats)
    else:
        main()
