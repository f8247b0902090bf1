"""Benchmark of the calibration core, with its baseline measured in the same run.

Prints:
- solve time (lm, identifiability precomputed) for 64 and 640 poses;
- stacked-Jacobian throughput: batched numpy vs a plain pinocchio per-pose loop
  (computeJointJacobians + updateFramePlacements + getFrameJacobian);
- wall time of the whole ``optcal calibrate`` command (a fresh process).
Targets (issue 2): 64 poses solved in <= 20 ms; ``optcal calibrate`` <= 1.5 s.

Run: ``.venv/bin/python benchmarks/calibrate.py``
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.models import default_setup_raw  # noqa: E402

DEMO_SETUP = default_setup_raw()

from optcal.files.measurement_file import write_measurements  # noqa: E402
from optcal.files.pose_set import PoseSet  # noqa: E402
from optcal.files.setup_file import setup_from_tables  # noqa: E402
from optcal.identification.identifiability import analyse_identifiability  # noqa: E402
from optcal.identification.problem_from_setup import build_problem  # noqa: E402
from optcal.kinematics.rigid_motion import frame_error  # noqa: E402
from optcal.solvers import solve_lm  # noqa: E402
from optcal.synthetic.simulation import Truth, simulate_measurements  # noqa: E402


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), float(np.median(times))


def main() -> None:
    setup = setup_from_tables(DEMO_SETUP)
    chain = setup.chain
    rng = np.random.default_rng(0)
    truth = Truth(
        np.deg2rad([1.0, -0.2, -0.3, 6.4, -8.4, -1.2]),
        setup.base.T_nominal @ frame_error([0.012, -0.01, 0.013], np.deg2rad([3, -3, 2.5])),
        setup.tool.T_nominal @ frame_error([0.01, 0.015, -0.01], np.deg2rad([-3, 2, 3])),
    )
    print("== solve (lm), nominal 20 mm / 5 deg away, paper offsets ==")
    for n in (64, 640):
        q = rng.uniform(chain.lower_rad, chain.upper_rad, size=(n, 6))
        problem = build_problem(
            setup, simulate_measurements(setup, PoseSet(chain.joint_names, q), truth, seed=1)
        )
        ident = analyse_identifiability(problem)
        t_ident = best_of(lambda p=problem: analyse_identifiability(p), 10)
        t_solve = best_of(lambda p=problem, i=ident: solve_lm(p, i), 10)
        r = solve_lm(problem, ident)
        print(
            f"  {n:4d} poses: solve best {t_solve[0] * 1e3:7.2f} ms (median {t_solve[1] * 1e3:7.2f}),"
            f" identifiability {t_ident[0] * 1e3:6.2f} ms, {r.solver.n_evaluations} evaluations,"
            f" converged={r.converged}"
        )

    print("== stacked identification Jacobian throughput (18 parameters) ==")
    for n in (64, 640, 6400):
        q = rng.uniform(chain.lower_rad, chain.upper_rad, size=(n, 6))
        poses = PoseSet(chain.joint_names, q)
        rates = {}
        for backend in ("numpy", "pinocchio"):
            problem = build_problem(setup, poses, backend=backend)
            x = problem.zero()
            t, _ = best_of(lambda p=problem, x=x: p.data_jacobian(x), 3 if backend == "pinocchio" else 10)
            rates[backend] = n / t
        print(
            f"  {n:5d} poses: numpy {rates['numpy']:10.0f} poses/s   pinocchio loop {rates['pinocchio']:9.0f} poses/s"
            f"   speed-up x{rates['numpy'] / rates['pinocchio']:.1f}"
        )

    print("== whole `optcal calibrate` command, 64 poses (fresh process) ==")
    with tempfile.TemporaryDirectory() as tmp:
        q = rng.uniform(chain.lower_rad, chain.upper_rad, size=(64, 6))
        meas = simulate_measurements(
            setup, PoseSet(chain.joint_names, q, labels=tuple(map(str, range(64)))), truth
        )
        write_measurements(Path(tmp) / "m.csv", meas)
        exe = Path(sys.executable).parent / "optcal"
        cmd = [
            str(exe),
            "calibrate",
            "--setup",
            str(ROOT / "examples" / "setup.toml"),
            "--data",
            str(Path(tmp) / "m.csv"),
            "--out",
            tmp,
        ]
        runs = []
        for _ in range(3):
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            runs.append(time.perf_counter() - t)
        print(f"  best {min(runs):.2f} s, median {np.median(runs):.2f} s (target <= 1.5 s)")


if __name__ == "__main__":
    main()
