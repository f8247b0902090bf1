"""Elastostatic calibration of the example leg, one run.

1. Predicted compliance std (Cramér-Rao, the setup's noise model) of 40 (pose, load)
   rows: the greedy D-optimal load plan (:func:`optcal.planners.design.load_design.plan_loads`)
   against random feasible loads at random poses and a single load direction
   (+z of the tool, the same magnitude) at random poses. Candidates: reachable poses
   of the example setup, loads ``± 40 N`` along and ``± 8 N·m`` about the tool's axes
   within both robots' torque limits (20 % margin).
2. A truth with 1e-4 rad/(N·m) in every joint (a humanoid's harmonic drives): the
   optimised plan is simulated and calibrated with and without ``[model] compliance``;
   the tool-position error at 50 random test poses under a test wrench (40 N along the
   world x at the tool) is printed for both, next to the truth's own deflection there.

Run: ``.venv/bin/python benchmarks/elastostatic.py``
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.app.setup_loading import load_setup  # noqa: E402
from optcal.files.pose_set import PoseSet  # noqa: E402
from optcal.files.setup_file import setup_from_tables  # noqa: E402
from optcal.identification.problem_from_setup import build_problem  # noqa: E402
from optcal.kinematics.forward_kinematics import fk  # noqa: E402
from optcal.kinematics.rigid_motion import frame_error, inverse_transform  # noqa: E402
from optcal.planners.design.load_design import (  # noqa: E402
    candidate_wrenches,
    feasible_loads,
    loaded_problem,
    plan_loads,
    predicted_std,
)
from optcal.planners.plan.plan_settings import plan_settings  # noqa: E402
from optcal.planners.pool.candidates import candidate_pool  # noqa: E402
from optcal.planners.reachability.measurer import measurer_reachability  # noqa: E402
from optcal.solvers.calibration import solve_calibration  # noqa: E402
from optcal.synthetic.simulation import Truth, simulate_measurements, true_poses  # noqa: E402

K = 40
C_TRUE = 1e-4  # rad/(N·m)
TEST_WRENCH = np.array([40.0, 0, 0, 0, 0, 0])  # world frame, at the tool origin


def _setups():
    rigid = load_setup(ROOT / "examples" / "setup.toml")
    raw = dict(rigid.raw)
    raw["model"] = {**raw.get("model", {}), "compliance": True}
    return rigid, setup_from_tables(raw, rigid.path, (ROOT / "examples"))


def _design_std(problem, q, w_world) -> np.ndarray:
    return predicted_std(loaded_problem(problem, q, w_world), "compliance")


def main() -> None:
    rigid, setup = _setups()
    chain, arm = setup.chain, setup.measurer
    settings = plan_settings(setup)
    q, _ = candidate_pool(chain.lower_rad, chain.upper_rad, 400, settings.joint_margin_rad, seed=4)
    T = setup.base.T_nominal @ fk(chain, q) @ setup.tool.T_nominal
    reach, _ = measurer_reachability(
        arm,
        T @ inverse_transform(settings.T_flange_tcp),
        arm.lower_rad,
        arm.upper_rad,
        settings.measurer_margin_rad,
    )
    q, a, T = q[reach.ok], reach.q_rad[reach.ok], T[reach.ok]
    W = candidate_wrenches(40.0, 8.0)
    t0 = time.perf_counter()
    ok = feasible_loads(setup, q, a, W, settings.T_flange_tcp)
    t_feasible = time.perf_counter() - t0
    print(
        f"{len(q)} reachable poses x {len(W)} loads (none, ±40 N, ±8 N·m along the tool axes): "
        f"{ok.sum()} feasible (pose, load) candidates ({t_feasible:.2f} s)"
    )
    design = build_problem(setup, PoseSet(chain.joint_names, q[:1]))
    t0 = time.perf_counter()
    plan = plan_loads(design, q, ok, W, K)
    t_plan = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    pose, load = np.nonzero(ok[:, 1:])
    pick = rng.choice(pose.size, K, replace=False)
    R = T[:, :3, :3]

    def world(i, w_tool):
        return np.concatenate([R[i] @ w_tool[:3], R[i] @ w_tool[3:]])

    random_w = np.array([world(i, W[1 + j]) for i, j in zip(pose[pick], load[pick], strict=True)])
    single = np.flatnonzero(ok[:, 5])  # +z force in the tool frame
    single = rng.choice(single, K, replace=False)
    single_w = np.array([world(i, W[5]) for i in single])
    stds = {
        "optimised (D)": plan.compliance_std(),
        "random loads": _design_std(design, q[pose[pick]], random_w),
        "single direction": _design_std(design, q[single], single_w),
    }
    to_deg = 180.0 / np.pi
    print(f"\npredicted compliance std, 1e-6 deg/(N·m), {K} rows each (plan in {t_plan:.2f} s):")
    print(f"{'design':<18}" + "".join(f"{j:>10}" for j in chain.joint_names) + f"{'rms':>10}")
    for name, s in stds.items():
        cells = "".join(f"{'undet.':>10}" if not np.isfinite(v) else f"{v * to_deg * 1e6:>10.4g}" for v in s)
        rms = np.sqrt(np.mean(s**2)) * to_deg * 1e6
        print(f"{name:<18}{cells}{'inf' if not np.isfinite(rms) else f'{rms:.4g}':>10}")
    base = np.sqrt(np.mean(stds["optimised (D)"] ** 2))
    for name in ("random loads", "single direction"):
        s = stds[name]
        if np.isfinite(s).all():
            print(f"  optimised / {name}: rms std x {base / np.sqrt(np.mean(s**2)):.2f}")
        else:
            print(f"  {name}: {np.count_nonzero(~np.isfinite(s))} compliance(s) undetermined")
    print(f"  distinct poses in the optimised plan: {len(set(plan.pose_index.tolist()))} of {K} rows")

    # 2. calibrate with and without compliance when the truth has it
    offsets = np.deg2rad([1.0, -0.2, -0.3, 6.4, -8.4, -1.2])
    truth = Truth(
        offsets,
        setup.base.T_nominal @ frame_error([0.004, -0.003, 0.002], np.deg2rad([0.5, -0.3, 0.4])),
        setup.tool.T_nominal @ frame_error([0.002, 0.003, -0.004], np.deg2rad([-0.4, 0.6, 0.2])),
        compliance=np.full(chain.n_joints, C_TRUE),
    )
    rows = PoseSet(chain.joint_names, q[plan.pose_index], wrench=plan.wrench_world)
    meas = simulate_measurements(setup, rows, truth, seed=1)
    q_test = rng.uniform(chain.lower_rad, chain.upper_rad, (50, chain.n_joints))
    w_test = np.broadcast_to(TEST_WRENCH, (50, 6)).copy()
    p_true = true_poses(setup, q_test, truth, w_test)[:, :3, 3]
    p_rigid_truth = true_poses(setup, q_test, dataclasses.replace(truth, compliance=None))[:, :3, 3]
    deflection = np.linalg.norm(p_true - p_rigid_truth, axis=1) * 1e3
    print(
        f"\ntruth: c = {C_TRUE:g} rad/(N·m) every joint; test wrench 40 N along world x at the tool: "
        f"deflection at 50 test poses mean {deflection.mean():.3f} mm, max {deflection.max():.3f} mm"
    )
    print(f"{'model':<24}{'mean mm':>10}{'rms mm':>10}{'max mm':>10}{'fit rms mm':>12}")
    for name, s in (("with compliance", setup), ("rigid (offsets only)", rigid)):
        t0 = time.perf_counter()
        result = solve_calibration(s, meas)
        dt = time.perf_counter() - t0
        test = result.problem.replace(
            q_rad=q_test,
            wrench=w_test,
            wrench_frame="world",
            T_world_tool_measured=None,
            p_markers_measured=None,
            pose_labels=None,
            torque_point=result.x,
        )
        err = np.linalg.norm(test.predict(result.x)[:, :3, 3] - p_true, axis=1) * 1e3
        fit = result.after.position_mm
        print(
            f"{name:<24}{err.mean():>10.4f}{np.sqrt(np.mean(err**2)):>10.4f}{err.max():>10.4f}"
            f"{np.sqrt(np.mean(fit**2)):>12.4f}   ({dt:.2f} s, converged {result.converged})"
        )


if __name__ == "__main__":
    main()
