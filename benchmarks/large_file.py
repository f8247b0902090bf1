"""Benchmark of ``optcal calibrate`` on large measurement files: this tree against a base commit, and the dense path.

For 1e4, 1e5 and 1e6 measured poses (full pose, random poses within the
limits of ``examples/setup.toml``, simulated on ``examples/truth.toml``), runs
the whole calibrate job (read the CSV, fit, write calibration.json, offsets.csv,
calibrated.urdf and, above 10000 poses, pose_residuals.csv) in a fresh process
each and prints its wall time, CPU time and peak RSS (``VmHWM`` of ``/proc/self/status``:
``ru_maxrss`` of a child can report its parent's peak), for this tree (``new``) and for a
git worktree of ``--base`` (``old``, default ``249661a``: main before issue 28's large-file
work; ``--base none`` leaves it out), the two alternating over ``--repeats`` (the minimum
printed), with whether the two wrote the same files byte for byte. The dense MINPACK path
(the stacked threshold raised above the file's size) of this tree is the other baseline, at
the sizes it fits here (default: up to 1e5), with the largest gap of its estimate from the
stacked one in stds. Targets: 1e6 rows in <= 2 min and <= 2 GB peak RSS (issue 17), <= 60 s
and <= 1 GB (issue 28).

Run: ``.venv/bin/python benchmarks/large_file.py [--sizes 1e4,1e5,1e6] [--dense-up-to 1e5] [--base REF] [--repeats 1]``
(pin BLAS threads: ``OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import argparse
import filecmp
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import optcal.app as jobs  # noqa: E402
from optcal.files.measurement_file import write_pose_list  # noqa: E402

SETUP = ROOT / "examples" / "setup.toml"
TRUTH = ROOT / "examples" / "truth.toml"

# one calibrate job in a fresh process, optcal from the tree given first: prints
# {"seconds", "cpu_seconds", "peak_rss_mb", ...} as JSON
_CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv.pop(1))
t0, c0 = time.perf_counter(), time.process_time()
import optcal.identification.stacked_qr as stacked_qr
import optcal.app as jobs
if sys.argv[4] == "dense":
    stacked_qr.DENSE_MAX_ROWS = 10**12
cal = jobs.calibrate(sys.argv[1], sys.argv[2])
cal.write(sys.argv[3])
seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
r = cal.result
# VmHWM: this process's own peak (ru_maxrss can carry the parent's peak across fork + exec)
hwm_kb = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
print(json.dumps({
    "seconds": seconds,
    "cpu_seconds": cpu,
    "peak_rss_mb": hwm_kb / 1024,
    "converged": bool(r.converged),
    "message": r.solver.message,
    "optcal": jobs.__file__,
    "x": r.x.tolist(),
    "std": [None if s != s else s for s in r.std.tolist()],
}))
"""


def _measurements(n: int, folder: Path) -> Path:
    setup = jobs.load_setup(SETUP)
    rng = np.random.default_rng(0)
    c = setup.chain
    q = rng.uniform(c.lower_rad, c.upper_rad, size=(n, c.n_joints))
    plan = write_pose_list(folder / f"plan_{n}.csv", c.joint_names, q)
    out = folder / f"measurements_{n}.csv"
    jobs.simulate(SETUP, plan, truth=TRUTH, seed=1).write(out)
    return out


def _run(tree: Path, data: Path, out: Path, path: str) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(tree), str(SETUP), str(data), str(out), path],
        capture_output=True,
        text=True,
        env=env,
        cwd=tree,
        check=True,
    )
    run = json.loads(done.stdout.strip().splitlines()[-1])
    if not run["optcal"].startswith(str(tree)):
        raise RuntimeError(f"the child imported {run['optcal']}, not the tree {tree}")
    return run


def _same_files(a: Path, b: Path) -> bool:
    """Whether two output folders hold the same files, byte for byte."""
    names = sorted(p.name for p in a.iterdir())
    if names != sorted(p.name for p in b.iterdir()):
        return False
    return all(filecmp.cmp(a / n, b / n, shallow=False) for n in names)


def _base_tree(ref: str, folder: Path) -> Path:
    tree = folder / "base"
    subprocess.run(["git", "worktree", "add", "--detach", "-q", str(tree), ref], cwd=ROOT, check=True)
    return tree


def _line(n: int, name: str, run: dict, extra: str = "") -> str:
    return (
        f"{n:>9} {name:>6} {run['seconds']:>8.1f} {run['cpu_seconds']:>8.1f} {run['peak_rss_mb']:>8.0f}  "
        f"{run['converged']!s:>9}  {extra}"
    )


def _timed(trees: dict[str, Path], data: Path, folder: Path, n: int, repeats: int) -> dict[str, dict]:
    """Each tree's best of ``repeats`` runs (alternating, the order flipped each round)."""
    best: dict[str, dict] = {}
    for k in range(repeats):
        for name in (list(trees) if k % 2 == 0 else list(trees)[::-1]):
            run = _run(trees[name], data, folder / f"cal_{n}_{name}_{k}", "auto")
            run["out"] = folder / f"cal_{n}_{name}_{k}"
            if name not in best or run["seconds"] < best[name]["seconds"]:
                best[name] = {**run, "peak_rss_mb": max(run["peak_rss_mb"], best.get(name, run)["peak_rss_mb"])}
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1e4,1e5,1e6", help="poses per file, comma-separated")
    ap.add_argument("--dense-up-to", default="1e5", help="largest size also run on the dense path (baseline)")
    ap.add_argument("--base", default="249661a", help="the commit to compare with ('none': this tree only)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per tree and size (the fastest printed)")
    args = ap.parse_args(argv)
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    dense_max = int(float(args.dense_up_to))
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    print(f"{'poses':>9} {'tree':>6} {'wall s':>8} {'cpu s':>8} {'peak MB':>8}  converged  vs old / vs dense")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        trees = {"new": ROOT}
        if args.base != "none":
            trees = {"old": _base_tree(args.base, folder), "new": ROOT}
        try:
            for n in sizes:
                data = _measurements(n, folder)
                runs = _timed(trees, data, folder, n, args.repeats)
                if "old" in runs:
                    old, new = runs["old"], runs["new"]
                    print(_line(n, "old", old))
                    same = "same files" if _same_files(old["out"], new["out"]) else "FILES DIFFER"
                    ratio = f"{old['seconds'] / new['seconds']:.2f}x faster, {same}"
                    print(_line(n, "new", new, ratio))
                else:
                    print(_line(n, "new", runs["new"]))
                if n <= dense_max:
                    dense = _run(ROOT, data, folder / f"cal_{n}_dense", "dense")
                    x, xd = np.array(runs["new"]["x"]), np.array(dense["x"])
                    std = np.array([np.nan if s is None else s for s in dense["std"]], dtype=float)
                    ok = np.isfinite(std) & (std > 0)
                    print(_line(n, "dense", dense, f"max |dx|/std of new vs dense {np.max(np.abs(x - xd)[ok] / std[ok]):.1e}"))
                sys.stdout.flush()
        finally:
            if "old" in trees:
                subprocess.run(["git", "worktree", "remove", "--force", str(trees["old"])], cwd=ROOT, check=False)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print("auto: the stacked R-factor path above 60000 data rows (10000 full poses), else dense MINPACK")


if __name__ == "__main__":
    main()
