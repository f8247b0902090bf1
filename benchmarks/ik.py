"""Benchmark of measurer reachability: closed-form IK swept over psi vs the numeric fallback.

Prints targets/s, all measured in this run on the same random reachable
targets (KUKA iiwa 14, configurations uniform within the hard limits):
- closed form (:func:`optcal.planners.reachability.spherical_arm_ik.reachability`), n_psi = 36 and 72, 1e4 targets;
- numeric fallback (:func:`optcal.planners.reachability.numeric_ik.numeric_reachability`, 8 seeds), 1000 targets.
Every target here is reachable, so each goes through the whole elbow-angle
sweep: the closed form's worst case. On the planner's pool (``benchmarks/plan.py``,
target >= 2e5 targets/s) a third of the targets are out of reach or fail
on the elbow alone and skip the sweep. Both run on one thread; "per CPU-s"
divides by the process's CPU time, which other processes on a shared machine
do not inflate.

Run: ``.venv/bin/python benchmarks/ik.py``
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.kinematics.chain import load_registered_chain  # noqa: E402
from optcal.kinematics.forward_kinematics import fk  # noqa: E402
from optcal.planners.reachability.elbow_sweep import reachability  # noqa: E402
from optcal.planners.reachability.numeric_ik import numeric_reachability  # noqa: E402
from optcal.planners.reachability.spherical_arm_ik import SphericalArm  # noqa: E402


def best_of(fn, repeat: int) -> tuple[float, float, object]:
    """Best wall time [s], the CPU time of that run [s] (wall minus time other processes took), result."""
    runs, out = [], None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        runs.append((time.perf_counter() - t, time.process_time() - c))
    wall, cpu = min(runs)
    return wall, cpu, out


def main() -> None:
    chain = load_registered_chain("iiwa14")
    arm = SphericalArm.from_chain(chain)
    lo, hi = chain.lower_rad, chain.upper_rad
    rng = np.random.default_rng(0)
    T = fk(chain, rng.uniform(lo, hi, size=(10_000, 7)))
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"== measurer reachability, iiwa 14, random reachable targets ({cpus} CPUs, one thread) ==")
    reachability(arm, T[:256], lo, hi)  # warm-up
    for n_psi in (36, 72):
        t, cpu, r = best_of(lambda n=n_psi: reachability(arm, T, lo, hi, n_psi=n), 5)
        print(
            f"  closed form, n_psi = {n_psi:2d}: {len(T) / t:9.0f} targets/s ({len(T) / cpu:7.0f} per CPU-s)"
            f"  {len(T)} targets in {t * 1e3:6.1f} ms, {r.ok.mean():.1%} found within the limits"
        )
    n = 1000
    t, cpu, r = best_of(lambda: numeric_reachability(chain, T[:n], lo, hi, n_seeds=8), 1)
    closed = reachability(arm, T[:n], lo, hi)
    d = closed.margin_rad - r.margin_rad
    print(
        f"  numeric (8 seeds)         : {n / t:9.1f} targets/s ({n / cpu:7.1f} per CPU-s)"
        f"  {n} targets in {t:6.2f} s, {r.ok.mean():.0%} found; the closed form finds {closed.ok.mean():.0%}"
    )
    print(
        f"  closed form's margin vs numeric's: more on {np.mean(d > 1e-9):.0%}, equal on"
        f" {np.mean(np.abs(d) <= 1e-9):.0%} (the elbow, fixed by the pose, binds), less on {np.mean(d < -1e-9):.0%}"
    )


if __name__ == "__main__":
    main()
