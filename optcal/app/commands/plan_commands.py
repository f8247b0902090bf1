"""The ``plan`` command: plan poses, ``--check`` an order, or ``--iso9283`` the pose test.

Each command: ``add_<command>(sub)`` defines its arguments, ``_cmd_<command>(args)`` runs its job
(imported on call, so ``--help`` loads no job).
"""

from __future__ import annotations

from optcal.app.commands.cli_arguments import add_common, parse_count, parse_sweep, sub_command
from optcal.app.commands.cli_output import (
    job_files,
    listed,
    print_warnings,
    print_written,
    progress_of,
    written_names,
)
from optcal.errors import ArgumentError

__all__ = ["add_plan"]


# plan --check: the flags it would ignore -> their argparse destinations (None / False: not given)
_CHECK_IGNORES = {
    "--poses": "poses",
    "--keep": "keep",
    "--sweep": "sweep",
    "--test-poses": "test_poses",
    "--no-session": "no_session",
    "--report": "report",
    "--backend": "backend",
    "--criterion": "criterion",
    "--pool": "pool",
    "--seed": "seed",
    "--iso9283": "iso9283",
    "--cycles": "cycles",
}


def _plan_mode_flags(args) -> None:
    """Refuse flags the chosen mode of ``plan`` would ignore (--check, --iso9283 or planning poses)."""
    given = {
        "--poses": args.poses is not None, "--keep": args.keep is not None, "--sweep": args.sweep is not None,
        "--test-poses": args.test_poses is not None, "--criterion": args.criterion is not None, "--no-session": args.no_session,
        "--cycles": args.cycles is not None, "--check": args.check is not None, "--iso9283": args.iso9283,
    }
    if args.check:  # refused by --check itself, every flag it would ignore named (_CHECK_IGNORES)
        return
    mode = "--iso9283" if args.iso9283 else None
    takes = {"--iso9283": {"--cycles"}, None: set(given) - {"--cycles", "--check", "--iso9283"}}[mode]
    ignored = [flag for flag, on in given.items() if on and flag != mode and flag not in takes]
    if ignored:
        what = f"with {mode}" if mode else "without --iso9283"
        raise ArgumentError(ignored[0], f"does not apply {what} (it would be ignored); drop it")


def _cmd_plan(args) -> int:
    from optcal.app.output_set import write_output_set

    _plan_mode_flags(args)

    if args.check:
        from optcal.app.session_check_job import check_session  # here: a plan does not import it (~10 ms)

        ignored = [flag for flag, given in _CHECK_IGNORES.items() if getattr(args, given) not in (None, False)]
        if ignored:
            raise ArgumentError(
                ", ".join(ignored), "would be ignored by --check (it checks the list as it is): drop them"
            )
        if args.reorder and args.out is None:
            raise ArgumentError("--reorder", "needs --out DIR (it writes reordered.csv there)")
        checked = check_session(args.setup, args.check, reorder=args.reorder)
        print_warnings(checked.session.warnings)
        print(checked.summary())
        if args.out is not None:
            print_written(args.out, written_names(args.out, checked))
        return 0
    if args.reorder:
        raise ArgumentError("--reorder", "goes with --check LIST.csv")
    if args.iso9283:
        return _plan_iso9283(args)
    if args.poses is None or args.out is None:
        raise ArgumentError("--poses N and --out DIR", "are required (or --check LIST.csv to check an existing order)")
    from optcal.app.plan_job import plan

    job = plan(
        args.setup,
        args.poses,
        pool=20000 if args.pool is None else args.pool,
        criterion="D" if args.criterion is None else args.criterion,
        seed=0 if args.seed is None else args.seed,
        test_poses=args.test_poses,
        sweep=args.sweep,
        backend=args.backend,
        progress=progress_of(args, "plan"),
        session=not args.no_session,
        keep=args.keep,
    )
    files = job_files(args, job, "plan")
    write_output_set(args.out, files, (*job.inputs, args.test_poses, args.keep))
    if job.planned.session is not None:
        print_warnings(job.planned.session.warnings)
    print(job.summary())
    print_written(args.out, listed(files))
    return 0


def _plan_iso9283(args) -> int:
    from optcal.app.iso9283_job import plan_iso9283

    if args.out is None:
        raise ArgumentError("--iso9283", "needs --out DIR (the folder of the plan and its session)")
    job = plan_iso9283(args.setup, cycles=30 if args.cycles is None else args.cycles, seed=0 if args.seed is None else args.seed)
    names = written_names(args.out, job)
    print(job.summary())
    print_written(args.out, names)
    return 0


def add_plan(sub) -> None:
    """``optcal plan``: its arguments."""
    p = sub_command(
        sub,
        "plan",
        "plan the measurement poses of a lab session (the shared workspace)",
        "Plan the poses to measure: candidates near the limb's joint limits, kept where the measurer can "
        "follow and the bodies keep clear, the subset that maximises the criterion, with a certified bound "
        "and baselines. Writes plan.csv, plan.json (and sweep.csv) into --out.",
        "optcal plan --setup examples/setup.toml --poses 30 --out out/plan --sweep 10:80",
    )
    p.add_argument("--setup", required=True, help="setup file (TOML): robot, measurer, base, tool, [plan]")
    p.add_argument("--poses", type=parse_count(1), help="number of poses to plan")
    p.add_argument(
        "--out",
        help="output folder (plan.csv, plan.json, sweep.csv, session.csv, leg_trajectory.yaml, "
        "measurements_template.csv); optional with --check",
    )
    p.add_argument(
        "--check",
        metavar="LIST.csv",
        help="check an existing pose order as a session instead of planning: its labels, its measure column "
        "(0 = via-pose) and its a1..a7 are read; exit 2 names every infeasible move and a feasible order when "
        "there is one",
    )
    p.add_argument(
        "--reorder",
        action="store_true",
        help="with --check: when the list's order is not runnable but another order of the same poses is, "
        "check that one and write it to --out as reordered.csv (with the session files; a warning says so)",
    )
    p.add_argument(
        "--no-session", action="store_true", help="poses only: skip chaining them into a checked session"
    )
    p.add_argument("--pool", type=parse_count(1), default=None, help="candidate pool size (default 20000)")
    p.add_argument(
        "--criterion",
        default=None,
        choices=["D", "A", "E", "O1", "O2", "O3", "O4", "G"],
        help="selection criterion (default D)",
    )
    p.add_argument("--test-poses", help="pose list (CSV) where the calibrated model matters (criterion G)")
    p.add_argument(
        "--keep",
        metavar="MEASURED.csv",
        help="poses already measured (pose list or measurement file), forced into the design: --poses N new "
        "poses are planned after them (the session starts at the last kept pose when the measurer can follow)",
    )
    p.add_argument("--sweep", type=parse_sweep, help="MIN:MAX: predicted std of every parameter against the plan size")
    p.add_argument(
        "--iso9283",
        action="store_true",
        help="plan the ISO 9283 pose test instead: the largest cube in the shared workspace, P1-P5 on a diagonal "
        "plane at one orientation, --cycles cycles chained as a session (no --poses)",
    )
    p.add_argument("--cycles", type=parse_count(2), default=None, help="cycles of the ISO 9283 test (default 30, the standard's)")
    p.add_argument("--report", action="store_true", help="also write report.html and figures/")
    p.add_argument(
        "--backend",
        choices=["numpy", "torch"],
        default=None,
        help="kinematics of the pool's information blocks (default: the fastest available)",
    )
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    add_common(p, "candidate pool seed (default 0)")
    p.set_defaults(func=_cmd_plan, seed=None)  # None: not given (--check refuses it), else 0
