"""The lab loop before the lab: plan -> rehearse (a true robot) -> the still poses of the bag -> calibrate.

Plans 30 poses on the example setup (seed 0), rehearses the session with
``examples/truth.toml`` as the robot (the paper's Table II offsets, a base and
tool off the nominal) and the elbow held (50 N·m/rad), reads the bag back with
rosbags, takes each dwell's still pose as a stand-in for ``optcal extract``
(both joint streams averaged over 20 ms at the dwell's middle, the pose by the
iiwa's forward kinematics), calibrates, and prints each offset against the
truth in units of its std, and the noise the residuals show against the
setup's model. Dwells during which the rehearsal saw a contact are also
dropped, in a second fit.

Run: ``.venv/bin/python benchmarks/rehearse_loop.py`` (a few minutes: the plan and an 8-minute session)
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import optcal  # noqa: E402
from optcal.app.rehearse_job import rehearse  # noqa: E402
from optcal.files.measurement_file import PoseSet  # noqa: E402
from optcal.kinematics.forward_kinematics import fk  # noqa: E402
from optcal.models import PAPER_OFFSETS_DEG  # noqa: E402
from optcal.planners.rehearsal.planned_session import read_planned_session  # noqa: E402
from optcal.planners.rehearsal.session_recording import START_STAMP_NS  # noqa: E402

WINDOW_S = 0.01  # half the averaging window at each dwell's middle


def _streams(bag: Path) -> dict:
    from rosbags.highlevel import AnyReader

    out: dict = {}
    with AnyReader([bag]) as reader:
        wanted = [c for c in reader.connections if c.topic in ("/leg/joint_states", "/lbr/joint_states")]
        for conn, stamp, raw in reader.messages(connections=wanted):
            out.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype).position))
    return {k: ((np.array([s for s, _ in v]) - START_STAMP_NS) / 1e9, np.array([p for _, p in v])) for k, v in out.items()}


def main() -> None:
    setup = optcal.load_setup(ROOT / "examples" / "setup.toml")
    with tempfile.TemporaryDirectory() as tmp:
        plan, out = Path(tmp) / "plan", Path(tmp) / "rehearsal"
        t = time.perf_counter()
        optcal.plan(setup, 30, seed=0).write(plan)
        print(f"planned 30 poses: {time.perf_counter() - t:.0f} s")
        t = time.perf_counter()
        job = rehearse(setup, plan, truth=ROOT / "examples" / "truth.toml", seed=1, elbow_stiffness_Nm_rad=50.0)
        job.write(out)
        print(f"rehearsed {job.result.duration_s:.0f} s of session: {time.perf_counter() - t:.0f} s; {job.result.headline()[:100]}")
        session = read_planned_session(plan, setup)
        (tl, ql), (ta, qa) = (_streams(out / "recording")[k] for k in ("/leg/joint_states", "/lbr/joint_states"))
    dwells = [s for s in session.segments if s.kind == "dwell"]
    q, T, touched = [], [], []
    for d in dwells:
        mid = 0.5 * (d.start_s + d.end_s)
        q.append(ql[np.abs(tl - mid) < WINDOW_S].mean(axis=0))
        T.append(fk(setup.measurer, qa[np.abs(ta - mid) < WINDOW_S].mean(axis=0)[None])[0])
        touched.append(any(c.start_s < d.end_s and c.end_s > d.start_s for c in job.result.contacts))
    poses = PoseSet(setup.chain.joint_names, np.array(q), np.array(T), True, tuple(str(k + 1) for k in range(len(q))), "bag")
    for label, keep in (("every dwell", np.ones(len(q), bool)), ("dwells without a contact", ~np.array(touched))):
        result = optcal.calibrate(setup, poses.subset(np.flatnonzero(keep))).result
        cells = []
        for j in setup.chain.joint_names:
            i = setup.parameters.index(f"offset.{j}")
            value, std = np.rad2deg(result.x[i]), np.rad2deg(result.std[i])
            z = (value - PAPER_OFFSETS_DEG[j]) / std if np.isfinite(std) and std > 0 else None
            cells.append(f"{j} {value:+.4f}" + (f" ({z:+.2f} sd)" if z is not None else " (convention)"))
        print(f"{label} ({keep.sum()} poses): " + ", ".join(cells))
        print(
            f"  noise from the residuals {result.noise_position_mm:.4g} mm, {result.noise_orientation_deg:.4g} deg "
            f"(the setup's model {1e3 * setup.noise.sigma_position_m:g} mm, "
            f"{np.rad2deg(setup.noise.sigma_orientation_rad):g} deg); chi2/dof {result.chi2_per_dof:.3f}"
        )


if __name__ == "__main__":
    main()
