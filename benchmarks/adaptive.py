"""Poses needed to reach a target std: static D-optimal plans, ``optcal next`` one pose at a time, random poses.

One run on the example setup (``examples/setup.toml``) with the simulated truth
``examples/truth.toml`` (noise from the setup's ``[noise]``, seeded). The target is
``TARGET_DEG`` on every determined joint offset (the ``[session] target_std`` rule of
``optcal next``, ``offset_deg``). "Reached" means the calibration of the measured poses
(lm, datum rule) reports every offset std at or below the target (model stds at the
estimate). All three draw their poses from one feasible pool (``POOL`` candidates):

- static: the greedy D-optimal plan at the nominal model (nested: the plan of size k is
  the first k of the plan of size k + 1), sizes increasing one at a time, each size
  simulated and calibrated;
- adaptive: the first ``START`` poses of the static plan, then ``next`` with K = 1 (the
  information blocks at the current estimate, the measured poses forced), each new pose
  simulated with noise and the data recalibrated;
- random: poses drawn uniformly from the pool, one at a time, recalibrated.

Run: ``.venv/bin/python benchmarks/adaptive.py`` (well under 2 minutes here).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.app.setup_loading import load_setup  # noqa: E402
from optcal.files.pose_set import PoseSet  # noqa: E402
from optcal.identification.design_information import design_information  # noqa: E402
from optcal.planners.design.greedy_design import greedy  # noqa: E402
from optcal.planners.plan.plan_design import design_problem  # noqa: E402
from optcal.planners.pool.feasible_pool import feasible_pool  # noqa: E402
from optcal.planners.scoring.next_best_poses import next_best_poses  # noqa: E402
from optcal.solvers.calibration import solve_calibration  # noqa: E402
from optcal.synthetic.simulation import load_truth, simulate_measurements  # noqa: E402

TARGET_DEG = 0.01
POOL = 3000
START = 8
CAP = 120
SEED = 1


def _measure(setup, truth, q_rad, seed):
    poses = PoseSet(setup.chain.joint_names, q_rad, labels=tuple(str(i + 1) for i in range(len(q_rad))))
    return simulate_measurements(setup, poses, truth, seed=seed)


def _worst_offset_std_deg(result) -> float:
    reg = result.problem.parameters
    idx = [i for i in reg.group_indices("offset") if np.isfinite(result.std[i]) and result.std[i] > 0]
    return float(max(result.std[i] * reg[i].to_display for i in idx))


def _reached(setup, measured) -> tuple[bool, object]:
    result = solve_calibration(setup, measured)
    return _worst_offset_std_deg(result) <= TARGET_DEG, result


def _append(measured: PoseSet, new: PoseSet) -> PoseSet:
    n = measured.n_poses
    return PoseSet(
        measured.joint_names,
        np.vstack([measured.q_rad, new.q_rad]),
        np.concatenate([measured.T_world_tool, new.T_world_tool]),
        True,
        tuple(str(i + 1) for i in range(n + new.n_poses)),
    )


def main() -> None:
    t0 = time.perf_counter()
    setup = load_setup(ROOT / "examples" / "setup.toml")
    truth = load_truth(ROOT / "examples" / "truth.toml", setup)
    pool = feasible_pool(setup, POOL, SEED)
    info = design_information(design_problem(setup, pool.q_rad))
    static_order = greedy(info.blocks, min(CAP, pool.size), F0=info.F0)
    rng = np.random.default_rng(SEED)
    # every pose is measured once, with its own noise draw, whatever the strategy that asks for it
    noise_seed = {int(i): SEED * 100_000 + int(i) for i in range(pool.size)}

    def measure(rows) -> PoseSet:
        parts = [_measure(setup, truth, pool.q_rad[[r]], noise_seed[int(r)]) for r in rows]
        out = parts[0]
        for p in parts[1:]:
            out = _append(out, p)
        return out

    counts = {}
    # static: nested greedy D-optimal plans of increasing size
    t = time.perf_counter()
    counts["static D-optimal plan"] = None
    for k in range(START, len(static_order) + 1):
        ok, _ = _reached(setup, measure(static_order[:k]))
        if ok:
            counts["static D-optimal plan"] = k
            break
    times = {"static D-optimal plan": time.perf_counter() - t}

    # adaptive: next one pose at a time from the first START static poses
    t = time.perf_counter()
    rows = [int(r) for r in static_order[:START]]
    measured = measure(rows)
    counts["next, one pose at a time"] = None
    while len(rows) <= CAP:
        ok, result = _reached(setup, measured)
        if ok:
            counts["next, one pose at a time"] = len(rows)
            break
        nb = next_best_poses(setup, result.problem, result.x, 1, result.identifiability, pool_size=POOL, seed=SEED)
        r = int(np.flatnonzero(np.all(pool.q_rad == nb.q_rad[0], axis=1))[0])  # the same pool (same seed)
        rows.append(r)
        measured = _append(measured, measure([r]))
    times["next, one pose at a time"] = time.perf_counter() - t

    # random: uniform pool poses, one at a time
    t = time.perf_counter()
    order = rng.permutation(pool.size)[:CAP]
    counts["random poses"] = None
    measured = measure(order[:START])
    for k in range(START, CAP + 1):
        if k > START:
            measured = _append(measured, measure(order[k - 1 : k]))
        try:
            ok, _ = _reached(setup, measured)
        except Exception:  # too few random poses may not determine every offset yet
            ok = False
        if ok:
            counts["random poses"] = k
            break
    times["random poses"] = time.perf_counter() - t

    print(f"adaptive sessions: poses needed for every joint offset std <= {TARGET_DEG} deg")
    print(f"example setup, truth examples/truth.toml, pool {POOL} (feasible {pool.size}), seed {SEED}, cap {CAP}")
    for name, k in counts.items():
        shown = f">{CAP} (cap)" if k is None else str(k)
        print(f"  {name:<28}{shown:>10} poses   ({times[name]:.1f} s)")
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
