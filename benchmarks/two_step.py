"""The paper's two-step algorithm against lm: time and accuracy over 200 simulated sessions.

Both on the same data (64 random poses within the limits, iiwa noise 0.15 mm /
0.01 deg, nominal 20 mm / 5 deg from the truth, the paper's offsets). Prints,
per determined parameter, the RMSE against the truth, the mean reported std
and rms(error / std) of each method, and their median solve times.

Run: ``.venv/bin/python benchmarks/two_step.py [n_seeds]``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.identification.identifiability import analyse_identifiability  # noqa: E402
from optcal.identification.problem_from_setup import build_problem  # noqa: E402
from optcal.solvers import solve_lm, solve_two_step  # noqa: E402
from optcal.synthetic.simulation import simulate_measurements  # noqa: E402
from tests.helpers import datum_truth, leg_setup, random_poses, truth_away, truth_vector  # noqa: E402


def main(n_seeds: int = 200) -> None:
    setup = leg_setup()
    truth = truth_away(setup, mm=20.0, deg=5.0)
    poses = random_poses(setup, 64, seed=0)
    x_true = truth_vector(setup, *datum_truth(setup, truth))
    names = setup.parameters.names
    ident = analyse_identifiability(build_problem(setup, poses))
    est = ident.estimated
    err = {"lm": [], "two-step": []}
    std = {"lm": [], "two-step": []}
    times = {"lm": [], "two-step": []}
    iters = []
    for seed in range(n_seeds):
        problem = build_problem(setup, simulate_measurements(setup, poses, truth, seed=seed))
        for method, solve in (("lm", solve_lm), ("two-step", solve_two_step)):
            t = time.perf_counter()
            r = solve(problem, ident)
            times[method].append(time.perf_counter() - t)
            assert r.converged, (method, seed, r.solver.message)
            err[method].append((r.x - x_true)[est])
            std[method].append(r.std[est])
            if method == "two-step":
                iters.append(r.solver.iterations)
    print(f"== two-step vs lm, {n_seeds} seeds, 64 poses ==")
    print(
        f"median time: lm {np.median(times['lm']) * 1e3:.1f} ms, two-step {np.median(times['two-step']) * 1e3:.1f} ms"
        f" (its own covariance from the estimating equations included); two-step rounds: median {np.median(iters):.0f},"
        f" max {max(iters)}"
    )
    print(
        f"{'parameter':<12} {'unit':<4} {'lm RMSE':>9} {'lm std':>9} {'lm z':>6} {'2s RMSE':>9} {'2s std':>9} {'2s z':>6}"
        f" {'RMSE ratio':>10}"
    )
    for j, i in enumerate(np.flatnonzero(est)):
        f = setup.parameters[i].to_display
        cells = []
        for method in ("lm", "two-step"):
            e = np.array(err[method])[:, j]
            s = np.array(std[method])[:, j]
            cells += [np.sqrt(np.mean(e**2)) * f, np.mean(s) * f, np.sqrt(np.mean((e / s) ** 2))]
        print(
            f"{names[i]:<12} {setup.parameters[i].unit:<4} {cells[0]:9.5f} {cells[1]:9.5f} {cells[2]:6.2f}"
            f" {cells[3]:9.5f} {cells[4]:9.5f} {cells[5]:6.2f} {cells[3] / cells[0]:10.1f}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200)
