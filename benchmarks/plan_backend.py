"""Which kinematics backend the planner's information blocks should use on a CPU.

Each row runs in a fresh process, so torch's import is counted as a plan pays it:
the leg's design information (``design_information`` of the pool's
``design_problem``) for N random configurations, numpy against torch, with one
BLAS/OpenMP thread; torch's import (torch and pytorch_kinematics) is printed apart,
and beside both the cost model that ``fastest_backend`` decides by
(:mod:`optcal.kinematics.backend_choice`: its per-pose constants come from this
script). The baseline is numpy in the same run.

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
from optcal.planners.plan.plan_design import design_problem
from tests.helpers import leg_setup
backend, n = sys.argv[1], int(sys.argv[2])
t_import = time.perf_counter()
if backend == "torch":
    import torch, pytorch_kinematics  # noqa: F401
t_import = time.perf_counter() - t_import
setup = leg_setup()
c = setup.chain
q = np.random.default_rng(0).uniform(c.lower_rad, c.upper_rad, size=(n, c.n_joints))
t = time.perf_counter()
design_information(design_problem(setup, q, backend))
print(f"{{time.perf_counter() - t:.3f}} {{t_import:.2f}}")
"""


def main() -> None:
    sys.path.insert(0, str(ROOT))
    from optcal.kinematics.backend_choice import (
        NUMPY_S_PER_POSE,
        TORCH_CPU_S_PER_POSE,
        backend_seconds,
        fastest_backend,
    )

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    code = _WORKER.format(root=str(ROOT))
    print(f"{'poses':>8} {'numpy s':>9} {'torch s':>9} {'import s':>9} {'per pose np / torch':>21}  "
          f"{'model np / torch s':>19}  choice")
    for n in (1000, 16000, 100000):
        row = []
        for backend in ("numpy", "torch"):
            out = subprocess.run([sys.executable, "-c", code, backend, str(n)], env=env, capture_output=True, text=True)
            row.append([float(v) for v in out.stdout.split()] if out.returncode == 0 else [float("nan")] * 2)
        (t_np, _), (t_torch, t_import) = row
        model = backend_seconds(n)
        print(f"{n:>8} {t_np:>9.3f} {t_torch + t_import:>9.3f} {t_import:>9.2f} "
              f"{t_np / n:>10.2e} / {t_torch / n:.2e}  {model['numpy']:>8.2f} / {model.get('torch', float('nan')):.2f}"
              f"  {fastest_backend(n)}")
    print(f"model constants: numpy {NUMPY_S_PER_POSE:.1e} s/pose, torch on the CPU {TORCH_CPU_S_PER_POSE:.1e} s/pose")


if __name__ == "__main__":
    main()
