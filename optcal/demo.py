"""``optcal demo``: the whole path on the built-in default, with a known answer.

AR-601M leg beside an iiwa 14 (the setup of the issue/README example), the
paper's recipe of 64 near-limit poses, a true robot with the paper's Table II
offsets and base/tool 10 mm / 2° away from the nominal, the iiwa's noise.
Calibrated twice: from the data alone (offset.q1 and offset.q6 held by the
datum convention) and with the priors a lab has (trunk frame touched with the
iiwa: 0.05 mm / 0.005°; adapter drawing: 0.1 mm / 0.05°), which determine all
six offsets.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np

from planners import corner_poses

from .atomic_write import write_json_atomic
from .calibration import calibrate
from .measurement_file import PoseSet, write_measurements, write_pose_list
from .rigid_motion import frame_error
from .setup_file import parse_setup
from .simulation import Truth, simulate_measurements
from .summary import calibration_summary
from .units import deg_to_rad, rad_to_deg, transform_to_xyz_rpy

__all__ = ["DEMO_SETUP", "PAPER_OFFSETS_DEG", "run_demo"]

DEMO_SETUP = {
    "robot": "ar601m-leg",
    "measurer": "iiwa14",
    "joints": {
        "limits_deg": {
            "q1": [-30, 30],
            "q2": [-25, 25],
            "q3": [-90, 30],
            "q4": [0, 120],
            "q5": [-45, 45],
            "q6": [-25, 25],
        }
    },
    "base": {"xyz_m": [0.95, 0.0, 0.55], "rpy_rad": [0.0, -1.5708, 0.0]},
    "tool": {"xyz_m": [0.0, 0.0, 0.08], "rpy_rad": [0.0, 3.14159, 0.0]},
    "noise": {"position_mm": 0.15, "orientation_deg": 0.01},
}
PAPER_OFFSETS_DEG = {"q1": 1.0, "q2": -0.2, "q3": -0.3, "q4": 6.4, "q5": -8.4, "q6": -1.2}
DATUM_STD = {"base": ([0.05] * 3, [0.005] * 3), "tool": ([0.1] * 3, [0.05] * 3)}


def _with_datum(raw: dict, truth: Truth, rng) -> dict:
    """The setup as a lab with a measured datum writes it: nominal = truth + datum error."""
    raw = copy.deepcopy(raw)
    for group, T_true in (("base", truth.T_world_base), ("tool", truth.T_foot_tool)):
        std_mm, std_deg = DATUM_STD[group]
        err = frame_error(rng.normal(0, np.array(std_mm) / 1000.0), deg_to_rad(rng.normal(0, std_deg)))
        xyz, rpy = transform_to_xyz_rpy(T_true @ err)
        raw[group] = {
            "xyz_m": xyz.tolist(),
            "rpy_rad": rpy.tolist(),
            "prior_std_xyz_mm": std_mm,
            "prior_std_rot_deg": std_deg,
        }
    return raw


def run_demo(out_dir="out/demo", seed: int = 0, echo=print) -> dict:
    """Run the demo, write its files under ``out_dir`` and return the timings [s]."""
    out = Path(out_dir)
    times = {}
    t0 = time.perf_counter()
    setup = parse_setup(DEMO_SETUP, "<built-in demo setup>")
    chain = setup.chain
    q = corner_poses(chain.lower_rad, chain.upper_rad, deg_to_rad(5.0))
    plan = PoseSet(chain.joint_names, q, labels=tuple(str(i + 1) for i in range(len(q))))
    times["plan"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    offsets = deg_to_rad([PAPER_OFFSETS_DEG[j] for j in chain.joint_names])
    truth = Truth(
        offsets,
        setup.base.T_nominal @ frame_error([0.008, -0.006, 0.0], deg_to_rad([1.2, -1.0, 0.8])),
        setup.tool.T_nominal @ frame_error([0.004, 0.005, -0.006], deg_to_rad([-1.0, 1.2, 1.0])),
    )
    measured = simulate_measurements(setup, plan, truth, seed=seed)
    times["simulate"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    result = calibrate(setup, measured)
    times["calibrate (data alone)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    setup_datum = parse_setup(
        _with_datum(DEMO_SETUP, truth, np.random.default_rng(seed + 1)), "<demo + datum>"
    )
    result_datum = calibrate(setup_datum, measured)
    times["calibrate (with datum)"] = time.perf_counter() - t0

    write_pose_list(out / "plan.csv", chain.joint_names, q)
    write_measurements(out / "measurements.csv", measured)
    write_json_atomic(out / "calibration.json", result.to_json())
    write_json_atomic(out / "calibration_with_datum.json", result_datum.to_json())

    echo("== optcal demo: AR-601M leg measured by an iiwa 14 (simulated lab session) ==")
    echo(f"plan: the paper's recipe, {len(q)} joint-box corners 5 deg inside the limits")
    echo("\n-- calibration from the data alone --")
    echo(calibration_summary(result, truth_offsets_rad=offsets))
    echo(
        "\n-- calibration with a lab datum (base touched: 0.05 mm/0.005 deg; tool drawing: 0.1 mm/0.05 deg) --"
    )
    echo(calibration_summary(result_datum, truth_offsets_rad=offsets))
    echo("\n-- summary: offsets, deg --")
    echo(f"  {'joint':<6} {'true':>8} {'data alone':>22} {'with datum':>22}")
    for j in chain.joint_names:
        i = setup.parameters.index(f"offset.{j}")
        cells = []
        for r in (result, result_datum):
            s = r.std[i]
            v = rad_to_deg(r.x[i])
            cells.append(f"{v:+8.4f} ± {rad_to_deg(s):.4f}" if np.isfinite(s) else f"{v:+8.4f} (convention)")
        echo(f"  {j:<6} {PAPER_OFFSETS_DEG[j]:+8.4f} {cells[0]:>22} {cells[1]:>22}")
    echo("  (data alone: q1 and q6 cannot be told apart from the base and tool; the datum resolves them)")
    echo("\n-- time per stage --")
    for k, v in times.items():
        echo(f"  {k:<24} {v * 1000:8.1f} ms")
    echo(f"\nfiles: {out}/plan.csv, measurements.csv, calibration.json, calibration_with_datum.json")
    return times
