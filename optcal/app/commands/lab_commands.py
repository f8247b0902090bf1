"""The lab session's commands: ``simulate``, ``rehearse`` (in MuJoCo), ``extract`` (a recording).

Each command: ``add_<command>(sub)`` defines its arguments, ``_cmd_<command>(args)`` runs its job
(imported on call, so ``--help`` loads no job).
"""

from __future__ import annotations

from optcal.app.commands.cli_arguments import add_common, parse_stiffness, sub_command
from optcal.app.commands.cli_output import job_files, listed, print_written, progress_of

__all__ = ["add_extract", "add_rehearse", "add_simulate"]


def _cmd_simulate(args) -> int:
    from optcal.app.simulate_job import simulate

    sim = simulate(args.setup, args.plan, truth=args.truth, seed=args.seed, position_only=args.position_only)
    sim.write(args.out)
    print(
        f"simulated {sim.measurements.n_poses} measurements "
        f"({'position only' if args.position_only else 'full pose'}, seed {args.seed}) -> {args.out}"
    )
    return 0


def _cmd_rehearse(args) -> int:
    from optcal.app.rehearse_job import rehearse

    job = rehearse(
        args.setup,
        args.plan,
        truth=args.truth,
        unchecked=args.unchecked,
        seed=args.seed,
        elbow_stiffness_Nm_rad=args.elbow_stiffness,
        record=not args.no_recording,
        progress=progress_of(args, "rehearse"),
    )
    files = job_files(args, job, "rehearse")
    from optcal.app.output_set import write_output_set

    write_output_set(args.out, files, job.inputs)
    print(job.summary())
    print_written(args.out, listed(files, ("figures/", "recording/")) + (["recording/"] if job.bag else []))
    return job.exit_code


def _cmd_extract(args) -> int:
    from optcal.app.extract_job import extract
    from optcal.app.output_set import write_output_set

    job = extract(args.setup, args.recording, plan=args.plan)
    files = job_files(args, job, "extract")
    write_output_set(args.out, files, job.inputs)
    print(job.summary())
    print_written(args.out, listed(files))
    return 0


def add_simulate(sub) -> None:
    """``optcal simulate``: its arguments."""
    p = sub_command(
        sub,
        "simulate",
        "synthetic measurements of a pose list on a known robot",
        "Measure a pose list on a known true robot (a truth file) with the setup's noise model.",
        "optcal simulate --setup examples/setup.toml --plan examples/plan.csv --truth examples/truth.toml "
        "--out out/measurements.csv --seed 1",
    )
    p.add_argument("--setup", required=True, help="setup file (TOML): model and noise")
    p.add_argument("--plan", required=True, help="pose list (CSV: joints in deg)")
    p.add_argument("--truth", required=True, help="truth file (TOML: [offsets_deg], optional [base], [tool])")
    p.add_argument("--out", required=True, help="measurement file to write (CSV)")
    p.add_argument("--position-only", action="store_true", help="write no a, b, c columns")
    add_common(p, "noise seed (default 0)")
    p.set_defaults(func=_cmd_simulate)


def add_rehearse(sub) -> None:
    """``optcal rehearse``: its arguments."""
    p = sub_command(
        sub,
        "rehearse",
        "run a planned session in MuJoCo before the robots move",
        "Rehearse the session of a plan folder in the MuJoCo physics engine: both robots from their URDFs, "
        "the planner's capsules as collision bodies, the foot welded to the flange, the limb driven along "
        "leg_trajectory.yaml as a joint_trajectory_controller plays it, the measurer in zero-impedance mode "
        "(gravity compensated, damped, the elbow free unless --elbow-stiffness holds it). Reports each move's "
        "deviation from the planned a1..a7, the least distance between the bodies and every contact, the "
        "torques against their limits and whether the measurer kept its branch; records the session as a "
        "ROS 2 bag (mcap) with the setup's instrument noise. Writes rehearsal.json, rehearsal_model.xml, "
        "recording/ and recording.toml into --out. Exit 1 when a contact, a limit or a branch change "
        "occurred (files written, flagged); 2 when the planner refuses the session (--unchecked rehearses it).",
        "optcal rehearse --setup examples/setup.toml --plan out/plan --out out/rehearsal --report",
    )
    p.add_argument("--setup", required=True, help="setup file (TOML)")
    p.add_argument("--plan", required=True, help="plan folder (leg_trajectory.yaml, session.csv; plan.json, plan.csv)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--truth", help="truth file (TOML: [offsets_deg], [base], [tool]): the robot as it really is")
    p.add_argument(
        "--unchecked", action="store_true", help="rehearse a session the planner's check refuses (to see what happens)"
    )
    p.add_argument(
        "--elbow-stiffness",
        type=parse_stiffness,
        default=None,
        metavar="K",
        help="null-space stiffness [N·m/rad] holding the measurer's elbow on the planned path (default 0: free)",
    )
    p.add_argument("--no-recording", action="store_true", help="write no ROS 2 bag")
    p.add_argument("--report", action="store_true", help="also write report.html and figures/")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    add_common(p, "seed of the recording's instrument noise (default 0)")
    p.set_defaults(func=_cmd_rehearse)


def add_extract(sub) -> None:
    """``optcal extract``: its arguments."""
    p = sub_command(
        sub,
        "extract",
        "measurements from a lab's recording: ROS bags or logs, still poses, clocks aligned",
        "Read a recording (ROS 2 bag folder or .mcap/.db3, ROS 1 .bag, CSV logs) as the setup's [recording] "
        "table names it: the limb's joint states, the measurer's joint states (pose by its model) or pose "
        "(PoseStamped or /tf), an optional wrench. Find the plateaus where both are still, average them "
        "(rotations by a proper mean), estimate the clock offset between the streams, remove frozen, "
        "duplicated and out-of-order samples, and with --plan match each plateau to a planned pose. Writes "
        "measurements.csv (as calibrate, score and next read it) and extract.json into --out.",
        "optcal extract --setup setup.toml --recording session_bag --plan out/plan --out out/extract --report",
    )
    p.add_argument("--setup", required=True, help="setup file (TOML) with a [recording] table (defaults: docs/extract.md)")
    p.add_argument(
        "--recording",
        required=True,
        nargs="+",
        help="the recording(s): ROS 2 bag folder, .mcap or .db3 file, ROS 1 .bag, CSV logs (one stream each)",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--plan", help="the planned session (a plan folder or its plan.csv): label the plateaus by it")
    p.add_argument("--report", action="store_true", help="also write report.html and figures/ (speeds, plateaus, offset)")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    p.set_defaults(func=_cmd_extract)
