"""Which kinematics backend the planner's information blocks should use on a CPU.

Each row runs in a fresh process, so torch's import (about 1 s) is counted as a
plan pays it: the leg's design information (``design_information`` of the pool's
``design_problem``) for N random configurations, numpy against torch, with one
BLAS/OpenMP thread. The baseline is numpy in the same run.

Run: ``.venv/bin/python benchmarks/plan_backend.py`` (about 30 s)
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_WORKER = """
import sys, time
t0 = time.perf_counter()
sys.path.insert(0, {root!r})
import numpy as np
from optcal.identification.design_information import design_information
from optcal.planners.plan.session_plan import design_problem
from tests.helpers import leg_setup
backend, n = sys.argv[1], int(sys.argv[2])
setup = leg_setup()
c = setup.chain
q = np.random.default_rng(0).uniform(c.lower_rad, c.upper_rad, size=(n, c.n_joints))
t = time.perf_counter()
design_information(design_problem(setup, q, backend))
print(f"{{time.perf_counter() - t:.3f}}")
"""


def main() -> None:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    code = _WORKER.format(root=str(ROOT))
    print(f"{'poses':>8} {'numpy s':>9} {'torch s':>9}  (information blocks, torch's import included)")
    for n in (1000, 16000, 100000):
        row = []
        for backend in ("numpy", "torch"):
            out = subprocess.run([sys.executable, "-c", code, backend, str(n)], env=env, capture_output=True, text=True)
            row.append(out.stdout.strip() if out.returncode == 0 else "failed")
        print(f"{n:>8} {row[0]:>9} {row[1]:>9}")


if __name__ == "__main__":
    main()
