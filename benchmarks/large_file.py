"""Benchmark of ``optcal calibrate`` on large measurement files, with the dense path as baseline.

For 1e4, 1e5 and 1e6 measured poses (full pose, random poses within the
limits of ``examples/setup.toml``, simulated on ``examples/truth.toml``), runs
the whole calibrate job (read the CSV, fit, write calibration.json, offsets.csv,
calibrated.urdf and, above 10000 poses, pose_residuals.csv) in a fresh process
each and prints its wall time and peak RSS (``VmHWM`` of ``/proc/self/status``:
``ru_maxrss`` of a child can report its parent's peak). The
baseline in the same run is the dense MINPACK path (the stacked threshold
raised above the file's size) at the sizes it fits here (default: up to 1e5).
Target (issue 17): 1e6 rows in <= 2 min and <= 2 GB peak RSS.

Run: ``.venv/bin/python benchmarks/large_file.py [--sizes 1e4,1e5,1e6] [--dense-up-to 1e5]``
(pin BLAS threads: ``OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import argparse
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

# one calibrate job in a fresh process: prints {"seconds", "peak_rss_mb", ...} as JSON
_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import optcal.identification.stacked_qr as stacked_qr
import optcal.app as jobs
if sys.argv[4] == "dense":
    stacked_qr.DENSE_MAX_ROWS = 10**12
cal = jobs.calibrate(sys.argv[1], sys.argv[2])
cal.write(sys.argv[3])
seconds = time.perf_counter() - t0
r = cal.result
# VmHWM: this process's own peak (ru_maxrss can carry the parent's peak across fork + exec)
hwm_kb = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
print(json.dumps({
    "seconds": seconds,
    "peak_rss_mb": hwm_kb / 1024,
    "converged": bool(r.converged),
    "message": r.solver.message,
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


def _run(data: Path, out: Path, path: str) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(SETUP), str(data), str(out), path],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1e4,1e5,1e6", help="poses per file, comma-separated")
    ap.add_argument("--dense-up-to", default="1e5", help="largest size also run on the dense path (baseline)")
    args = ap.parse_args(argv)
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    dense_max = int(float(args.dense_up_to))
    print(f"{'poses':>9} {'path':>8} {'seconds':>9} {'peak RSS MB':>12}  converged  max |dx|/std vs dense")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for n in sizes:
            data = _measurements(n, folder)
            runs = {"auto": _run(data, folder / f"cal_{n}", "auto")}
            if n <= dense_max:
                runs["dense"] = _run(data, folder / f"cal_{n}_dense", "dense")
            for path, run in runs.items():
                gap = ""
                if "dense" in runs and path == "auto":
                    x, xd = np.array(run["x"]), np.array(runs["dense"]["x"])
                    std = np.array([np.nan if s is None else s for s in runs["dense"]["std"]], dtype=float)
                    ok = np.isfinite(std) & (std > 0)
                    gap = f"{np.max(np.abs(x - xd)[ok] / std[ok]):.1e}"
                print(
                    f"{n:>9} {path:>8} {run['seconds']:>9.1f} {run['peak_rss_mb']:>12.0f}  "
                    f"{run['converged']!s:>9}  {gap}"
                )
            sys.stdout.flush()
    print("auto: the stacked R-factor path above 60000 data rows (10000 full poses), else dense MINPACK")


if __name__ == "__main__":
    main()
