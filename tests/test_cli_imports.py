"""The command line imports only what a command needs (issue 28): ``--version`` and ``--help``
no numpy, scipy or pinocchio; ``calibrate`` neither the planner's machinery, the reports nor
matplotlib (of the planner only the settings modules that check its setup tables)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "pinocchio", "matplotlib", "cvxpy", "torch", "mujoco", "rosbags")
# the planner's modules that check a setup's [plan], [[plan.obstacles]] and [session] tables:
# every command reports a mistake anywhere in the setup before any work (optcal.app.setup_loading)
SETUP_CHECKS = {
    "optcal.planners",
    "optcal.planners.clearance",
    "optcal.planners.clearance.capsule_model",
    "optcal.planners.plan",
    "optcal.planners.plan.plan_settings",
    "optcal.planners.session",
    "optcal.planners.session.acceleration_limits",  # [session] acceleration_deg_s2 checked against the model
    "optcal.planners.session.session_settings",
}


def _loaded_after(argv: list[str]) -> dict:
    """Run ``optcal ARGV`` in a fresh interpreter: its exit code and the modules it loaded."""
    code = (
        "import contextlib, io, json, sys\n"
        "from optcal.app.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    rc = main({argv!r})\n"
        f"heavy = sorted(m for m in {HEAVY!r} if m in sys.modules)\n"
        "ours = sorted(m for m in sys.modules if m.startswith(('optcal.planners', 'optcal.reports', 'optcal.solvers')))\n"
        "print(json.dumps({'rc': rc, 'heavy': heavy, 'ours': ours}))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(done.stdout.splitlines()[-1])


def test_version_and_help_import_no_scientific_stack():
    for argv in (["--version"], ["--help"], ["calibrate", "--help"], ["plan", "--help"]):
        loaded = _loaded_after(argv)
        assert loaded["rc"] == 0, argv
        assert loaded["heavy"] == [] and loaded["ours"] == [], (argv, loaded)


def test_calibrate_loads_neither_the_planner_nor_the_reports(tmp_path):
    loaded = _loaded_after(
        ["calibrate", "--setup", "examples/setup.toml", "--data", "examples/measurements.csv", "--out", str(tmp_path / "cal")]
    )
    assert loaded["rc"] == 0
    assert (tmp_path / "cal" / "calibration.json").exists()
    assert {"numpy", "scipy", "pinocchio"} <= set(loaded["heavy"])  # it did calibrate
    assert set(loaded["heavy"]) == {"numpy", "scipy", "pinocchio"}, loaded["heavy"]
    assert "optcal.solvers.lm" in loaded["ours"]
    assert {m for m in loaded["ours"] if not m.startswith("optcal.solvers")} <= SETUP_CHECKS, loaded["ours"]


def test_compensate_of_commanded_joints_loads_no_solver(tmp_path):
    """Targets at the commanded joints (no tool poses to check the units of) need no least-squares solver:
    scipy.optimize (0.4 s) is not imported."""
    import optcal

    optcal.calibrate(str(ROOT / "examples/setup.toml"), str(ROOT / "examples/measurements.csv")).write(tmp_path / "cal")
    loaded = _loaded_after(["compensate", "--setup", "examples/setup.toml", "--calibration", str(tmp_path / "cal"),
                            "--targets", "examples/targets.csv", "--out", str(tmp_path / "comp")])  # fmt: skip
    assert loaded["rc"] == 0 and (tmp_path / "comp" / "compensated.csv").exists()
    assert not [m for m in loaded["ours"] if m.startswith("optcal.solvers")], loaded["ours"]
