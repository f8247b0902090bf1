"""``optcal rehearse`` on a session of about 5 minutes, against the bare MuJoCo step rate of the same model.

Plans a session on the example setup (24 poses, pool 3000, seed 0: not timed), then prints

- the floor: the bare step rate of the rehearsal's model (``mujoco.rollout`` of zero controls,
  every step in C) and the session's steps at that rate;
- the drive alone (the limb's servo references, the measurer's controller, every step
  handed out, the metrics), free elbow and held elbow;
- the whole job (drive, metrics, the ROS 2 bag: limb 500 Hz, iiwa 1 kHz, pose 100 Hz),
  against the goal: a 5-minute session in <= 30 s (>= 10x real time).

Run: ``.venv/bin/python benchmarks/rehearse.py``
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
from optcal.planners.rehearsal.physics_model import build_physics_model  # noqa: E402
from optcal.planners.rehearsal.planned_session import read_planned_session  # noqa: E402
from optcal.planners.rehearsal.rehearsal_settings import RehearsalSettings  # noqa: E402
from optcal.planners.rehearsal.session_rehearsal import rehearse_session  # noqa: E402

GOAL_S = 30.0  # wall time of a 5-minute session


def _bare_rate(pm, steps: int) -> float:
    """Steps per second of the model stepped in C with zero controls."""
    import mujoco
    import mujoco.rollout

    data = mujoco.MjData(pm.model)
    mujoco.mj_forward(pm.model, data)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(pm.model, spec))
    mujoco.mj_getState(pm.model, data, state, spec)
    control = np.zeros((1, steps, pm.model.nu))
    t = time.perf_counter()
    mujoco.rollout.rollout(pm.model, data, state[None], control)
    return steps / (time.perf_counter() - t)  # wall: on a shared machine, as loaded as the runs it is compared with


def main() -> None:
    setup = optcal.load_setup(ROOT / "examples" / "setup.toml")
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        optcal.plan(setup, 24, pool=3000, seed=0).write(Path(tmp) / "plan")
        print(f"planned the session (24 poses, pool 3000): {time.perf_counter() - t:.1f} s (not part of the figures)")
        session = read_planned_session(Path(tmp) / "plan", setup)
        minutes = session.duration_s / 60
        steps = int(np.ceil(session.duration_s / RehearsalSettings().timestep_s))
        print(f"session: {session.duration_s:.1f} s ({minutes:.2f} min), {len(session.moves)} moves, {steps} engine steps of 1 ms")
        pm = build_physics_model(setup, setup.chain, setup.base.T_nominal, setup.tool.T_nominal, RehearsalSettings())
        rate = _bare_rate(pm, steps)
        floor = steps / rate
        print(f"bare MuJoCo (rollout in C, same model): {rate:,.0f} steps/s -> {floor:.2f} s for the session ({session.duration_s / floor:.0f}x real time)")
        for name, settings in (("free elbow", RehearsalSettings()), ("held elbow", RehearsalSettings(elbow_stiffness_Nm_rad=50.0))):
            t, cpu = time.perf_counter(), time.process_time()
            result = rehearse_session(setup, session, settings=settings)
            wall, cpu = time.perf_counter() - t, time.process_time() - cpu
            print(
                f"drive + metrics, {name}: {wall:.2f} s ({session.duration_s / wall:.0f}x real time, "
                f"{wall / floor:.1f}x the bare floor; CPU {cpu:.1f} s); verdict: {result.headline()[:90]}"
            )
        for name, stiffness in (("free elbow", None), ("held elbow", 50.0)):
            t, cpu = time.perf_counter(), time.process_time()
            job = optcal.rehearse(setup, Path(tmp) / "plan", elbow_stiffness_Nm_rad=stiffness)
            files = job.files()
            wall, cpu = time.perf_counter() - t, time.process_time() - cpu
            size = sum(len(v) for k, v in files.items() if k.startswith("recording/")) / 1e6
            per_5_min = wall * 5 / minutes
            ok = "meets" if per_5_min <= GOAL_S else "MISSES"
            print(
                f"whole job with the bag, {name}: {wall:.2f} s ({session.duration_s / wall:.0f}x real time; "
                f"{per_5_min:.1f} s per 5 minutes of session: {ok} the {GOAL_S:.0f} s goal), bag {size:.0f} MB; "
                f"CPU {cpu:.1f} s ({cpu * 5 / minutes:.1f} s per 5 minutes: the wall time on an idle core)"
            )


if __name__ == "__main__":
    main()
