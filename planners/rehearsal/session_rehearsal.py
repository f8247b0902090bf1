"""Rehearse a planned session: the planner's own check first, then the model built, driven and accounted for.

:func:`check_planned_session` applies the planner's checks (the measurer's reach
and limits minus ``[plan] measurer_margin_deg``, the limb's limits, the bodies
``[plan] clearance_mm`` apart) at every waypoint of ``session.csv``: the
rehearsal refuses a session its own planner refuses, unless asked not to
check (``--unchecked``), which is how a session known to be bad is shown to
fail in the engine too. :func:`rehearse_session` builds the MuJoCo model
(:mod:`.physics_model`) of the true robot (a truth file's offsets and frames,
else the setup's nominal), drives it (:mod:`.session_drive`), hands every
block to the metrics (:mod:`.rehearsal_metrics`) and to any other consumer
(the recording, :mod:`.session_recording`), and returns the
:class:`~optcal.planners.rehearsal.rehearsal_result.RehearsalResult`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

import numpy as np

from optcal.errors import ModelError, SetupError
from optcal.files.setup_file import Setup
from optcal.files.units import m_to_mm
from optcal.kinematics.chain import Chain
from optcal.option_words import option
from optcal.planners.reachability.spherical_arm_ik import SphericalArm
from optcal.planners.rehearsal.physics_model import PhysicsModel, build_physics_model
from optcal.planners.rehearsal.planned_session import PlannedSession
from optcal.planners.rehearsal.rehearsal_metrics import RehearsalMetrics, configuration_branch
from optcal.planners.rehearsal.rehearsal_result import RehearsalResult
from optcal.planners.rehearsal.rehearsal_settings import RehearsalSettings
from optcal.planners.rehearsal.session_drive import DriveBlock, drive_session
from optcal.planners.session.runnable_session import SessionError
from optcal.planners.session.session_chaining import session_settings_of
from optcal.planners.session.transition_check import TRANSITION_REASONS, SessionArm
from optcal.synthetic.simulation import Truth

__all__ = ["check_planned_session", "rehearse_session", "true_robot"]


def check_planned_session(setup: Setup, session: PlannedSession) -> None:
    """The planner's checks at every waypoint; a SessionError names the first failing one and its move."""
    try:
        arm = SphericalArm.from_chain(setup.planning_measurer())
    except ModelError as err:
        raise SetupError(
            f"{setup.path}: the session check needs the measurer's closed form ({err}); "
            f"pass {option('unchecked', True)} to rehearse without it"
        ) from None
    settings = session_settings_of(setup)
    branch = session.branch if session.branch is not None else int(configuration_branch(arm, session.q_measurer_rad[:1])[0])
    checker = SessionArm(setup, arm, branch, settings.resolution_rad, settings.usable_speed_rad_s)
    _, clearance, reason = checker.evaluate(session.q_limb_rad, session.q_measurer_rad)
    bad = np.flatnonzero(reason != "ok")
    if bad.size:
        i = int(bad[0])
        t = float(session.t_s[i])
        where = next((s.label for s in session.segments if s.start_s <= t <= s.end_s), "the session")
        extra = f" ({m_to_mm(clearance[i]):.0f} mm)" if np.isfinite(clearance[i]) else ""
        raise SessionError(
            f"{session.folder}/session.csv row {i + 2} (t = {t:.2f} s, {where}): "
            f"{TRANSITION_REASONS.get(str(reason[i]), str(reason[i]))}{extra}; the planner refuses this session "
            f"(optcal plan --check does too); fix the plan, or pass {option('unchecked', True)} to rehearse it anyway"
        )


def true_robot(setup: Setup, truth: Truth | None) -> tuple[Chain, np.ndarray, np.ndarray, np.ndarray]:
    """``(limb chain, T_world_base, T_foot_tool, offsets_rad)`` of the robot the rehearsal drives."""
    if truth is None:
        T_world_base, T_foot_tool = setup.base.T_nominal, setup.tool.T_nominal
        if T_world_base is None or T_foot_tool is None:
            raise SetupError(f"{setup.path}: the rehearsal places the limb at the nominal [base] and [tool]: give both")
        return setup.chain, T_world_base, T_foot_tool, np.zeros(setup.chain.n_joints)
    if truth.session_frames or truth.compliance is not None:
        raise SetupError(
            "the rehearsal drives one rigid robot: a truth file with [sessions] or compliances is not modelled; "
            "give one with [offsets_deg], [base] and [tool] only"
        )
    return truth.chain or setup.chain, truth.T_world_base, truth.T_foot_tool, np.asarray(truth.offsets_rad, float)


def rehearse_session(
    setup: Setup,
    session: PlannedSession,
    truth: Truth | None = None,
    settings: RehearsalSettings | None = None,
    consumers: Iterable[Callable[[DriveBlock], None]] = (),
    physics: PhysicsModel | None = None,
) -> RehearsalResult:
    """Rehearse ``session`` (module docstring); ``consumers`` are called with every drive block;
    ``physics``: the model of this setup, truth and settings when it is built already."""
    import mujoco

    settings = RehearsalSettings() if settings is None else settings
    limb, T_world_base, T_foot_tool, dq = true_robot(setup, truth)
    pm = build_physics_model(setup, limb, T_world_base, T_foot_tool, settings) if physics is None else physics
    metrics = RehearsalMetrics(
        setup, session, pm, limb, T_world_base, T_foot_tool, dq, settings.steps_per("control_period_s")
    )
    consumers = list(consumers)
    t0 = time.perf_counter()
    steps = 0
    for block in drive_session(pm, session, settings, dq):
        metrics.add(block)
        for consume in consumers:
            consume(block)
        steps += block.t_s.size
    wall = time.perf_counter() - t0
    engine: dict[str, str | float | None] = {
        "mujoco": mujoco.__version__,
        "timestep_s": settings.timestep_s,
        "integrator": "implicitfast",
        "steps": steps,
        "wall_s": wall,
        "real_time_factor": session.duration_s / wall if wall > 0 else None,
    }
    elbow = (
        f"held: null-space stiffness {settings.elbow_stiffness_Nm_rad:g} N·m/rad toward the planned configuration"
        if settings.elbow_held
        else "free: gravity compensation and joint damping only"
    )
    return metrics.report(engine, elbow, settings.to_json(), pm.notes, dq if truth is not None else None)
