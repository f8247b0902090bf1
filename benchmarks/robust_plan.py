"""Plans at the nominal model against plans for every robot the prior allows, checked at the true robot.

The truth: the paper's full Table II offsets and the tool of ``tests/test_lab_loop.py``
(6 mm / 1.2 deg off). For each seed, a 12-pose plan (pool 4000) on the demo setup (no
prior: the nominal model only) and on the demo setup with the prior of a lab that expects
offsets of that size (offsets 3 deg, the tool 3 mm / 0.5 deg, ``[plan] robust_k = 3``:
12 prior corners); each plan's timed waypoints are then checked on the true robot, the
iiwa at the planned elbow angle (its limits minus the margin, reach, clearance), and the
least clearance, iiwa margin and branch margin there are printed with the plan's time.

Run: ``.venv/bin/python benchmarks/robust_plan.py [SEEDS]`` (default 0,1,2; about a minute per plan)
"""

from __future__ import annotations

import csv
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import optcal  # noqa: E402
from optcal.files.setup_tables import FrameSpec  # noqa: E402
from optcal.planners.session.session_arm import BRANCH_JOINTS, session_arm  # noqa: E402
from optcal.planners.session.session_settings import session_settings_of  # noqa: E402
from optcal.synthetic.simulation import load_truth  # noqa: E402
from tests.test_lab_loop import FULL_OFFSETS_DEG, lab_setup_text, truth_text  # noqa: E402


def at_truth(setup, plan_dir: Path, truth_path: Path) -> dict:
    """The plan's timed waypoints on the true robot: share kept, why not, least clearance and margins."""
    truth = load_truth(truth_path, setup)
    rows = list(csv.DictReader(open(plan_dir / "session.csv")))
    q = np.deg2rad([[float(r[j]) for j in setup.chain.joint_names] for r in rows])
    a = np.deg2rad([[float(r[f"a{i}"]) for i in range(1, 8)] for r in rows])
    branch = json.loads((plan_dir / "plan.json").read_text())["session"]["measurer_branch"]
    plan = {**setup.raw.get("plan", {}), "robust_k": 0.0, "branch_margin_deg": 0.0}  # the truth alone
    true_setup = dataclasses.replace(
        setup, base=FrameSpec(truth.T_world_base), tool=FrameSpec(truth.T_foot_tool), raw={**setup.raw, "plan": plan}
    )
    arm = session_arm(true_setup, session_settings_of(setup), branch, truth.offsets_rad)
    q_arm = arm.solve(q, arm.arm.arm_angle(a))
    margin, clearance, why = arm.evaluate(q, q_arm)
    bad = dict(zip(*np.unique(why[why != "ok"], return_counts=True), strict=True))
    finite = clearance[np.isfinite(clearance)]
    return {
        "kept": float(np.mean(why == "ok")),
        "failed": {str(k): int(v) for k, v in bad.items()},
        "least_clearance_mm": float(1e3 * finite.min()) if finite.size else None,
        "least_margin_deg": float(np.rad2deg(np.min(margin))),
        "least_branch_margin_deg": float(np.rad2deg(np.nanmin(np.abs(q_arm[:, BRANCH_JOINTS])))),
    }


def main() -> None:
    seeds = [int(s) for s in (sys.argv[1] if len(sys.argv) > 1 else "0,1,2").split(",")]
    setups = {"nominal (no prior)": (ROOT / "examples" / "setup.toml").read_text(), "robust (prior, k = 3)": lab_setup_text()}
    with tempfile.TemporaryDirectory() as tmp:
        truth = Path(tmp) / "truth.toml"
        truth.write_text(truth_text(FULL_OFFSETS_DEG))
        for name, text in setups.items():
            path = Path(tmp) / f"{len(name)}.toml"
            path.write_text(text)
            setup = optcal.load_setup(path)
            for seed in seeds:
                t = time.perf_counter()
                out = Path(tmp) / f"plan-{len(name)}-{seed}"
                optcal.plan(setup, 12, pool=4000, seed=seed).write(out)
                dt = time.perf_counter() - t
                r = at_truth(setup, out, truth)
                print(f"{name:22s} seed {seed}: plan {dt:5.1f} s; at the truth {100 * r['kept']:5.1f} % of the "
                      f"waypoints kept {r['failed'] or ''}, least clearance {r['least_clearance_mm']:.0f} mm, "
                      f"iiwa margin {r['least_margin_deg']:.1f} deg, branch margin {r['least_branch_margin_deg']:.1f} deg",
                      flush=True)


if __name__ == "__main__":
    main()
