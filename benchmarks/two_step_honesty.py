"""Are the two-step's own stds honest? rms(error / std) and 95 % coverage per parameter over many seeds.

Noise 0.15 mm / 0.01 deg (the iiwa's). Three ways to run:

- ``random [n_seeds] [n_poses]``: one design (N random poses within the limits,
  the tests' truth 20 mm / 5 deg away), many noise draws, through the batched
  fast path of :mod:`optcal.solvers.two_step_equations` (each session's fixed
  point and first-order std, the same as ``solve_two_step`` computes, held equal
  by tests/test_two_step.py); also the valley-corrected std
  (:mod:`optcal.solvers.two_step_valley`) on the first ``n_valley`` sessions.
- ``corners [n_placements] [first]``: issue 19's recipe, a placement per session
  (the 2^6 corners 0.5-5 deg inside the limits, drawn per placement; base
  5 mm / 1 deg and tool 3 mm / 1 deg away): each session's fixed point by the fast
  path from a first-order start, its first-order std and the reported one
  (first order with its valley by the score interval), as in the test.
- ``corners-solver [n_placements] [first]``: the same placements through
  ``solve_two_step`` itself (the alternation, its spurious-fixed-point checks),
  over the sessions it calls converged: what a user gets.

The sampling std of an rms over S sessions is about 1/sqrt(2 S) (0.022 at 1000),
of a coverage sqrt(0.95 * 0.05 / S) (0.0069 at 1000).

Run: ``.venv/bin/python benchmarks/two_step_honesty.py corners 1000``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.identification.identifiability import analyse_identifiability  # noqa: E402
from optcal.identification.problem_from_setup import build_problem  # noqa: E402
from optcal.solvers import solve_two_step  # noqa: E402
from optcal.solvers.two_step_equations import (  # noqa: E402
    fixed_point_covariance,
    fixed_point_sensitivity,
    solve_fixed_points,
)
from optcal.solvers.two_step_valley import valley_covariance  # noqa: E402
from tests.helpers import (  # noqa: E402
    corner_measured,
    datum_truth,
    leg_setup,
    random_poses,
    truth_away,
    truth_vector,
    two_step_fast_path,
)


def _table(names, units, displays, columns: dict[str, np.ndarray], spread) -> None:
    print(f"{'parameter':<12}" + "".join(f" {k + ' rms z':>16} {'95% cov':>8}" for k in columns) + f" {'std':>10}")
    for j, name in enumerate(names):
        row = f"{name:<12}"
        for z in columns.values():
            zj = z[:, j]
            row += f" {np.sqrt(np.mean(zj**2)):16.3f} {np.mean(np.abs(zj) < 1.959964):8.3f}"
        print(row + f" {np.median(spread[:, j]) * displays[j]:10.5f} {units[j]}")


def random_design(n_seeds: int = 4000, n_poses: int = 24, n_valley: int = 500) -> None:
    setup = leg_setup()
    truth = truth_away(setup)
    design = build_problem(setup, random_poses(setup, n_poses, seed=3))
    own = np.flatnonzero(analyse_identifiability(design).estimated)
    x_true = truth_vector(setup, *datum_truth(setup, truth))
    S, N = n_seeds, design.n_poses
    T_true = design.predict(x_true)
    y = np.random.default_rng(19).normal(size=(S, N, 6))
    T = design.noise.perturb(np.tile(T_true, (S, 1, 1, 1)), y)
    problem = design.replace(T_world_tool_measured=T[0])
    t = time.perf_counter()
    D0 = fixed_point_sensitivity(problem, x_true, T_true[None], own)[0]
    X0 = np.tile(x_true, (S, 1))
    X0[:, own] += y.reshape(S, -1) @ D0.T
    X, ok = solve_fixed_points(problem, T, own, x0=X0, tol=1e-9)
    C = np.concatenate([fixed_point_covariance(problem, X[i : i + 500], T[i : i + 500], own) for i in range(0, S, 500)])
    C = C[:, own[:, None], own[None, :]]
    seconds = time.perf_counter() - t
    std = np.sqrt(np.einsum("sii->si", C))
    z = (X - x_true)[:, own] / std
    m = min(n_valley, S)
    t = time.perf_counter()
    std_valley = np.array(
        [
            np.sqrt(np.diag(valley_covariance(problem.replace(T_world_tool_measured=T[k]), X[k], own, C[k]).covariance))
            for k in range(m)
        ]
    )
    valley_seconds = time.perf_counter() - t
    print(
        f"== two-step own std, design random ({N} poses), {S} seeds, {ok.sum()} converged, "
        f"{seconds / S * 1e3:.2f} ms per session (first order); the valley-corrected std on the first {m}: "
        f"{valley_seconds / m * 1e3:.0f} ms per session =="
    )
    reg = setup.parameters
    names = [reg[i].name for i in own]
    units = [reg[i].unit for i in own]
    displays = [reg[i].to_display for i in own]
    _table(names, units, displays, {"first order": z[ok]}, std)
    print(f"-- the first {m} seeds: first order against the reported (valley-corrected) std")
    _table(names, units, displays, {"first order": z[:m], "reported": (X - x_true)[:m, own] / std_valley}, std_valley)


def corners(n_placements: int = 1000, first: int = 0, solver: bool = False) -> None:
    own = None
    z_first, z, spread = [], [], []
    n_out = 0
    t = time.perf_counter()
    for seed in range(first, first + n_placements):
        setup, problem, x_true, T_true, y = corner_measured(seed)
        if own is None:
            own = np.flatnonzero(analyse_identifiability(problem).estimated)
            reg = setup.parameters
        if solver:
            result = solve_two_step(problem)
            if not result.converged:
                n_out += 1
                continue
            x = result.x
            first_order = result.to_json()["two_step"]["first_order_std"]
            s_first = np.array([first_order[reg[i].name] / reg[i].to_display for i in own])
            s = result.std[own]
        else:
            found = two_step_fast_path(problem, x_true, T_true, y, own)
            if found is None:
                n_out += 1
                continue
            x, s_first, s = found
        error = (x - x_true)[own]
        z_first.append(error / s_first)
        z.append(error / s)
        spread.append(s)
    seconds = time.perf_counter() - t
    how = "solve_two_step, converged sessions only" if solver else "the fast path"
    left = "not converged or spurious" if solver else "without a fixed point near the truth"
    print(
        f"== two-step own std, issue 19's corner recipe, placements {first}..{first + n_placements - 1} "
        f"({how}): {len(z)} sessions, {n_out} {left}, {seconds / n_placements * 1e3:.0f} ms per session =="
    )
    print(f"sampling std: rms {1 / np.sqrt(2 * len(z)):.4f}, coverage {np.sqrt(0.95 * 0.05 / len(z)):.4f}")
    _table(
        [reg[i].name for i in own],
        [reg[i].unit for i in own],
        [reg[i].to_display for i in own],
        {"first order": np.array(z_first), "reported": np.array(z)},
        np.array(spread),
    )


def main(args: list[str]) -> None:
    kind = args[0] if args else "random"
    numbers = [int(a) for a in args[1:]]
    with threadpool_limits(1):
        if kind == "random":
            random_design(*numbers)
        elif kind in ("corners", "corners-solver"):
            corners(*numbers, solver=kind == "corners-solver")
        else:
            sys.exit(f"unknown design {kind!r}: random, corners or corners-solver")


if __name__ == "__main__":
    main(sys.argv[1:])
