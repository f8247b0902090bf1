"""Geometry levels on a synthetic leg with link-length errors and axis misalignments.

Truth: every joint placement of the AR-601M leg off by ~3 mm (per axis, 1 sigma)
and 0.1-0.5 deg per axis, the paper's offsets, base/tool 5 mm / 1 deg from the
nominal, iiwa noise. 150 random poses, 20 % held out. Prints, per level: the
number of parameters and of identifiable ones, the fit and held-out residuals
against the noise floor, and the solve time.

Run: ``.venv/bin/python benchmarks/geometry.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.files.setup_file import with_geometry  # noqa: E402
from optcal.identification.parameters import GEOMETRY_LEVELS  # noqa: E402
from optcal.results.holdout import holdout_validation  # noqa: E402
from optcal.solvers.calibration import solve_calibration  # noqa: E402
from optcal.synthetic.simulation import simulate_measurements  # noqa: E402
from tests.helpers import leg_setup, random_poses  # noqa: E402
from tests.test_geometry import geometric_truth  # noqa: E402


def main() -> None:
    setup = leg_setup()
    truth = geometric_truth(setup)
    meas = simulate_measurements(setup, random_poses(setup, 150, seed=4), truth, seed=5)
    floor = np.sqrt(3) * 0.15
    table = holdout_validation(setup, meas, 0.2).to_json()["levels"]
    print(f"== geometry levels: 150 poses (120 fit, 30 held out); noise floor (rms |e|) {floor:.3f} mm ==")
    print(
        f"{'level':<8} {'params':>6} {'identifiable':>12} {'fit rms mm':>10} {'held-out rms mm':>15}"
        f" {'held-out / floor':>16} {'held-out deg':>12} {'solve ms':>9}"
    )
    for level in GEOMETRY_LEVELS:
        s = with_geometry(setup, level)
        t = time.perf_counter()
        for _ in range(3):
            solve_calibration(s, meas)
        ms = (time.perf_counter() - t) / 3 * 1e3
        row = table[level]
        ho = row["held_out"]
        print(
            f"{level:<8} {row['n_parameters']:>6d} {row['n_estimated']:>12d} {row['fit']['position_mm']['rms']:10.4f}"
            f" {ho['position_mm']['rms']:15.4f} {ho['position_mm']['rms'] / floor:16.2f}"
            f" {ho['orientation_deg']['rms']:12.5f} {ms:9.1f}"
        )


if __name__ == "__main__":
    main()
