"""Predicted against empirical precision: a Monte Carlo of 2000 sessions of the example plan.

Prints, per determined parameter, the predicted std (noise model, Cramér-Rao),
the empirical std and RMSE of 2000 simulated sessions calibrated with lm, and
their ratio; and the time of a full `score` of the plan.

Run: ``.venv/bin/python benchmarks/score.py [runs]``
"""

from __future__ import annotations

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


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)
