"""The paper's simulation claims, and more, on the built-in AR-601M + iiwa 14 setup.

Prints four tables and saves plots to benchmarks/out/:
1. noise-free data: recovery whatever the offset size, with and without an
   initial base/tool (lm and two-step);
2. noise 0 … 1 mm: offset error (RMSE over seeds) and reported std, two-step and lm;
3. the paper's recipe (joint-box corners near the limits, kept where the iiwa
   can follow) against optimised plans of the same size and of 64 poses, and
   the smallest optimised plan reaching the recipe's predicted precision;
4. what the paper's formulation reports for q1 and q6 (two-step's sub-step
   values from different initial guesses) against what is identifiable.

Run: ``.venv/bin/python benchmarks/paper_study.py [seeds per noise level, default 30]``
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.models import PAPER_OFFSETS_DEG, default_setup_raw  # noqa: E402

DEMO_SETUP = default_setup_raw()

from optcal.files.pose_set import PoseSet  # noqa: E402
from optcal.files.setup_file import setup_from_tables  # noqa: E402
from optcal.files.units import transform_to_xyz_rpy  # noqa: E402
from optcal.kinematics.rigid_motion import frame_error  # noqa: E402
from optcal.planners.plan.session_plan import plan_session  # noqa: E402
from optcal.planners.pool.paper_recipe import corner_poses  # noqa: E402
from optcal.planners.pool.shared_workspace import shared_workspace  # noqa: E402
from optcal.solvers.calibration import solve_calibration  # noqa: E402
from optcal.synthetic.simulation import Truth, simulate_measurements, true_poses  # noqa: E402

OUT = ROOT / "benchmarks" / "out"
JOINTS = ("q1", "q2", "q3", "q4", "q5", "q6")


def _truth(setup, scale=1.0, mm=10.0, deg=2.0, seed=0):
    rng = np.random.default_rng(seed)
    d, w = rng.normal(size=3), rng.normal(size=3)
    err = frame_error(d / np.linalg.norm(d) * mm / 1000, w / np.linalg.norm(w) * np.deg2rad(deg))
    d2, w2 = rng.normal(size=3), rng.normal(size=3)
    err2 = frame_error(d2 / np.linalg.norm(d2) * mm / 1000, w2 / np.linalg.norm(w2) * np.deg2rad(deg))
    offsets = scale * np.deg2rad([PAPER_OFFSETS_DEG[j] for j in JOINTS])
    return Truth(offsets, setup.base.T_nominal @ err, setup.tool.T_nominal @ err2)


def _bare(raw):
    raw = copy.deepcopy(raw)
    del raw["base"], raw["tool"]
    return setup_from_tables(raw)


def table_noise_free(setup, poses):
    print("\n== 1. noise-free data: max |error| of q2..q5 [deg] and of the predicted poses [mm] ==")
    print(
        f"{'offsets':<12} {'start':<22} {'lm q2-q5':>10} {'lm poses':>10} {'2-step q2-q5':>13} {'2-step poses':>13}"
    )
    rows = []
    for scale in (1.0, 3.0, 10.0):
        truth = _truth(setup, scale=scale)
        exact = PoseSet(poses.joint_names, poses.q_rad, true_poses(setup, poses.q_rad, truth), True)
        for start, s in (("nominal 10 mm / 2 deg", setup), ("no base/tool at all", _bare(DEMO_SETUP))):
            cells = []
            for method in ("lm", "two-step"):
                r = solve_calibration(s, exact, method=method)
                err = np.rad2deg(np.abs(r.x[1:5] - truth.offsets_rad[1:5])).max()
                cells += [err, r.after.position_mm.max()]
            rows.append((scale, start, *cells))
            print(
                f"{'x' + format(scale, 'g') + ' Table II':<12} {start:<22} {cells[0]:10.1e} {cells[1]:10.1e}"
                f" {cells[2]:13.1e} {cells[3]:13.1e}"
            )
    return rows


def table_noise(setup, poses, n_seeds):
    print(f"\n== 2. noise: RMSE over {n_seeds} sessions and mean reported std of q2..q5 [deg] ==")
    levels = (0.0, 0.1, 0.25, 0.5, 1.0)
    print(
        f"{'noise mm':>8} {'method':<9} "
        + " ".join(f"{j + ' rmse':>10} {j + ' std':>9}" for j in JOINTS[1:5])
        + f" {'ms':>7}"
    )
    results = {}
    truth = _truth(setup)
    for sigma in levels:
        raw = copy.deepcopy(DEMO_SETUP)
        raw["noise"] = {"position_mm": max(sigma, 1e-9), "orientation_deg": max(sigma / 15.0, 1e-11)}
        s = setup_from_tables(raw)
        for method in ("lm", "two-step"):
            errs, stds, times = [], [], []
            for seed in range(n_seeds if sigma > 0 else 1):
                m = simulate_measurements(s, poses, truth, seed=seed)
                t = time.perf_counter()
                r = solve_calibration(s, m, method=method)
                times.append(time.perf_counter() - t)
                errs.append(np.rad2deg(r.x[1:5] - truth.offsets_rad[1:5]))
                stds.append(np.rad2deg(r.std[1:5]))
            rmse = np.sqrt(np.mean(np.square(errs), axis=0))
            std = np.mean(stds, axis=0)
            results[(sigma, method)] = (rmse, std)
            print(
                f"{sigma:8.2f} {method:<9} "
                + " ".join(f"{a:10.4f} {b:9.4f}" for a, b in zip(rmse, std, strict=True))
                + f" {1e3 * np.median(times):7.1f}"
            )
    return levels, results


def table_designs(setup):
    print("\n== 3. the paper's recipe against optimised plans (predicted std, deg / mm) ==")
    chain = setup.chain
    corners = corner_poses(chain.lower_rad, chain.upper_rad, np.deg2rad(5.0))
    ok = shared_workspace(setup, corners).ok
    k_recipe = int(ok.sum())
    plan64 = plan_session(setup, 64, pool_size=20000, sweep=(6, 64))
    recipe = next(b for b in plan64.baselines if b.name == "paper recipe")
    sweep = plan64.sweep
    names = list(recipe.predicted_std)
    smallest = None
    for j, k in enumerate(sweep["sizes"]):
        if all(sweep["predicted_std"][n][j] <= recipe.predicted_std[n] for n in names):
            smallest = k
            break
    d_equal = next(
        (k for k, ld in zip(sweep["sizes"], sweep["log_det"], strict=True) if ld >= recipe.log_det), None
    )
    same = plan_session(setup, k_recipe, pool_size=20000)
    print(
        f"  recipe: {len(corners)} corners 5 deg inside the limits, {k_recipe} of them in the shared workspace"
    )
    print(f"{'parameter':<12} {'recipe':>10} {'opt same k':>11} {'opt 64':>10}")
    for n in names:
        print(
            f"{n:<12} {recipe.predicted_std[n]:10.4g} {same.plan.predicted_std[n]:11.4g} {plan64.plan.predicted_std[n]:10.4g}"
        )
    print(f"{'poses':<12} {k_recipe:10d} {k_recipe:11d} {64:10d}")
    print(
        f"{'D-eff':<12} {100 * recipe.d_efficiency:9.1f}% {100 * same.plan.d_efficiency:10.1f}% "
        f"{100 * plan64.plan.d_efficiency:9.1f}%"
    )
    ratio = max(same.plan.predicted_std[n] / recipe.predicted_std[n] for n in names)
    print(f"  the optimised plan of the recipe's size: worst std ratio to the recipe {ratio:.2f}")
    print(
        f"  smallest optimised plan with log det >= the recipe's (same D-precision): {d_equal} poses "
        f"(the recipe needs {k_recipe})"
    )
    print(
        f"  smallest optimised plan with every std <= the recipe's: {smallest} poses "
        "(D-optimal plans trade a little q3 for everything else)"
    )
    return plan64, recipe, smallest, k_recipe


def table_unidentifiable(setup, poses):
    print("\n== 4. q1 and q6: what the paper's formulation reports against what is identifiable ==")
    truth = _truth(setup, seed=1)
    m = simulate_measurements(setup, poses, truth, seed=0)
    print(f"  truth: q1 = {PAPER_OFFSETS_DEG['q1']:+.3f} deg, q6 = {PAPER_OFFSETS_DEG['q6']:+.3f} deg")
    print(f"{'nominal base/tool':<26} {'two-step q1':>12} {'two-step q6':>12} {'lm q1, q6 (data alone)':>24}")
    rows = []
    for k, (mm, deg) in enumerate(((0.5, 0.1), (5.0, 1.0), (10.0, 2.0), (20.0, 5.0))):
        off = _truth(setup, mm=mm, deg=deg, seed=10 + k)  # its frames: the setup's nominal moved
        raw = copy.deepcopy(DEMO_SETUP)
        for g, T_true, T_off, T_nom in (
            ("base", truth.T_world_base, off.T_world_base, setup.base.T_nominal),
            ("tool", truth.T_foot_tool, off.T_foot_tool, setup.tool.T_nominal),
        ):
            xyz, rpy = transform_to_xyz_rpy(T_true @ np.linalg.inv(T_nom) @ T_off)  # truth moved by mm / deg
            raw[g] = {"xyz_m": xyz.tolist(), "rpy_rad": rpy.tolist()}
        s = setup_from_tables(raw)
        two = solve_calibration(s, m, method="two-step").to_json()["two_step"]["offsets_as_iterated_deg"]
        lm = solve_calibration(s, m).to_json()["offsets"]
        said = "not identifiable" if lm["q1"]["std_deg"] is None and lm["q6"]["std_deg"] is None else "?"
        rows.append((mm, deg, two["q1"], two["q6"]))
        print(
            f"{f'{mm:g} mm / {deg:g} deg from the truth':<26} {two['q1']:+12.3f} {two['q6']:+12.3f} {said:>24}"
        )
    print("  the two-step values follow the initial guess, not the truth; from the data alone optcal reports")
    print(
        "  q1 and q6 as not identifiable (std null); a datum (base/tool prior) determines them (`optcal demo`)."
    )
    return rows


def plots(levels, results, plan64, recipe):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    OUT.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    for method, style in (("lm", "-o"), ("two-step", "--s")):
        ax.plot(
            levels[1:], [results[(s, method)][0][3] for s in levels[1:]], style, label=f"{method} q5 RMSE"
        )
        ax.plot(
            levels[1:],
            [results[(s, method)][0][2] for s in levels[1:]],
            style,
            alpha=0.5,
            label=f"{method} q4 RMSE",
        )
    ax.set_xlabel("position noise [mm] (orientation noise scaled like the iiwa's)")
    ax.set_ylabel("offset RMSE [deg]")
    ax.set_yscale("log")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.savefig(OUT / "paper_study_noise.png", dpi=110, bbox_inches="tight")
    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    sw = plan64.sweep
    for n in ("offset.q2", "offset.q3", "offset.q4", "offset.q5"):
        line = ax.plot(sw["sizes"], sw["predicted_std"][n], label=f"{n} optimised")[0]
        ax.axhline(
            recipe.predicted_std[n], color=line.get_color(), ls=":", label=f"{n} recipe ({recipe.n_poses})"
        )
    ax.set_xlabel("poses")
    ax.set_ylabel("predicted std [deg]")
    ax.set_yscale("log")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.savefig(OUT / "paper_study_designs.png", dpi=110, bbox_inches="tight")
    print(f"\nplots: {OUT}/paper_study_noise.png, paper_study_designs.png")


def main(n_seeds: int = 30) -> None:
    setup = setup_from_tables(DEMO_SETUP)
    plan = plan_session(setup, 30, pool_size=10000)
    poses = PoseSet(setup.chain.joint_names, plan.q_rad)
    print("== the paper's study on the built-in setup: 30 optimised poses in the shared workspace ==")
    table_noise_free(setup, poses)
    levels, results = table_noise(setup, poses, n_seeds)
    plan64, recipe, _, _ = table_designs(setup)
    table_unidentifiable(setup, poses)
    plots(levels, results, plan64, recipe)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 30)
