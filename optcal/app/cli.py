"""The ``optcal`` command line: parse, call the jobs (``optcal/app/*_job.py``), print, write.

Exit codes: 0 ok; 1 a calibration did not converge (results written,
flagged); 2 bad input (one line on stderr naming the fix, nothing written);
3 an unexpected error (one line and where to report it; ``--debug`` shows
the traceback).
"""

from __future__ import annotations

import argparse
import re
import sys
import traceback

from optcal.errors import ArgumentError, OptcalError

__all__ = ["main"]

ISSUES = "the optcal issue tracker (with the command, the setup and the data)"
EXIT_CODES = """exit codes:
  0  ok
  1  a calibration did not converge (results written, flagged)
  2  bad input: one line on stderr naming the fix; nothing written
  3  unexpected error: one line (--debug for the traceback); please report it"""

# library argument -> the flag that sets it (for ArgumentError messages)
_FLAGS = {
    "n_poses": "--poses",
    "pool_size": "--pool",
    "criterion": "--criterion",
    "test_poses_rad": "--test-poses",
    "sweep": "--sweep",
    "add": "--add",
    "monte_carlo_runs": "--monte-carlo",
    "fraction": "--holdout",
    "max_evaluations": "--max-evaluations",
    "method": "--method",
    "loss": "--loss",
    "std_from": "--std-from",
    "backend": "--backend",
    "seed": "--seed",
    "alpha": "--alpha",
    "poses": "--poses",
    "n_next": "--poses",
    "keep": "--keep",
    "noise_from_data": "--noise-from-data",
    "session": "--session",
    "targets": "--targets",
    "cycles": "--cycles",
    "elbow_stiffness_Nm_rad": "--elbow-stiffness",
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) naming the subcommand's help."""

    def error(self, message: str):
        message = re.sub(r"^argument ([^:]+): ", r"\1 ", " ".join(message.split()))
        print(f"optcal: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(2)


def _version() -> str:
    from optcal import __version__

    return f"optcal {__version__}"


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    return v


def _count(low: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {low}, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {low}, got {text!r}")
        return v

    return parse


def _sweep(text: str) -> tuple[int, int]:
    try:
        lo, hi = (int(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be MIN:MAX poses, e.g. 10:80, got {text!r}") from None
    if not 1 <= lo <= hi:
        raise argparse.ArgumentTypeError(f"MIN:MAX needs 1 <= MIN <= MAX, got {text!r}")
    return lo, hi


def _progress(args, label: str):
    from optcal.app.progress import Progress

    return Progress(label, enabled=True if args.progress else None)


def _rendered(job, progress) -> dict:
    """The job's report files, with its progress line (rendering takes seconds)."""
    progress("rendering the report", 0, 1)
    files = job.render_report().files()
    progress("rendering the report", 1, 1)
    return files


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


def _print_warnings(lines) -> None:
    for line in lines:
        print(f"optcal: warning: {line}", file=sys.stderr)


def _print_written(out, names) -> None:
    print(f"wrote {out}/" + ", ".join(names))


def _cmd_calibrate(args) -> int:
    from optcal.app.calibrate_job import calibrate

    job = calibrate(
        args.setup,
        args.data[0] if len(args.data) == 1 else args.data,
        method=args.method,
        loss=args.loss,
        std_from=args.std_from,
        holdout=args.holdout,
        seed=args.seed,
        strict=args.strict,
        noise_from_data=True if args.noise_from_data else None,  # None: the setup's [noise] estimate
        max_evaluations=args.max_evaluations,
        allow_duplicates=args.allow_duplicates,
        base_joint=args.base_joint,
    )
    for line in job.warnings:
        print(f"optcal: warning: {line}", file=sys.stderr)
    files = job.files()
    if args.report:
        files.update(_rendered(job, _progress(args, "calibrate")))
    from optcal.app.output_set import write_output_set

    write_output_set(args.out, files, job.inputs)
    print(job.summary())
    _print_written(args.out, [n for n in files if not n.startswith("figures/")])
    return 0 if job.converged else 1


def _cmd_simulate(args) -> int:
    from optcal.app.simulate_job import simulate

    sim = simulate(args.setup, args.plan, truth=args.truth, seed=args.seed, position_only=args.position_only)
    sim.write(args.out)
    print(
        f"simulated {sim.measurements.n_poses} measurements "
        f"({'position only' if args.position_only else 'full pose'}, seed {args.seed}) -> {args.out}"
    )
    return 0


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
    from optcal.app.plan_job import plan
    from optcal.app.session_check_job import check_session

    _plan_mode_flags(args)

    if args.check:
        ignored = [flag for flag, given in _CHECK_IGNORES.items() if getattr(args, given) not in (None, False)]
        if ignored:
            raise ArgumentError(
                ", ".join(ignored), "would be ignored by --check (it checks the list as it is): drop them"
            )
        if args.reorder and args.out is None:
            raise ArgumentError("--reorder", "needs --out DIR (it writes reordered.csv there)")
        checked = check_session(args.setup, args.check, reorder=args.reorder)
        _print_warnings(checked.session.warnings)
        print(checked.summary())
        if args.out is not None:
            write_output_set(args.out, checked.files(), checked.inputs)
            _print_written(args.out, list(checked.files()))
        return 0
    if args.reorder:
        raise ArgumentError("--reorder", "goes with --check LIST.csv")
    if args.iso9283:
        return _plan_iso9283(args)
    if args.poses is None or args.out is None:
        raise ArgumentError("--poses N and --out DIR", "are required (or --check LIST.csv to check an existing order)")
    job = plan(
        args.setup,
        args.poses,
        pool=20000 if args.pool is None else args.pool,
        criterion="D" if args.criterion is None else args.criterion,
        seed=0 if args.seed is None else args.seed,
        test_poses=args.test_poses,
        sweep=args.sweep,
        backend=args.backend,
        progress=_progress(args, "plan"),
        session=not args.no_session,
        keep=args.keep,
    )
    files = job.files()
    if args.report:
        files.update(_rendered(job, _progress(args, "plan")))
    write_output_set(args.out, files, (*job.inputs, args.test_poses, args.keep))
    if job.session.session is not None:
        _print_warnings(job.session.session.warnings)
    print(job.summary())
    _print_written(args.out, [n for n in files if not n.startswith("figures/")])
    return 0


def _plan_iso9283(args) -> int:
    from optcal.app.iso9283_job import plan_iso9283
    from optcal.app.output_set import write_output_set

    if args.out is None:
        raise ArgumentError("--iso9283", "needs --out DIR (the folder of the plan and its session)")
    job = plan_iso9283(args.setup, cycles=30 if args.cycles is None else args.cycles, seed=0 if args.seed is None else args.seed)
    write_output_set(args.out, job.files(), job.inputs)
    print(job.summary())
    _print_written(args.out, list(job.files()))
    return 0


def _cmd_score(args) -> int:
    from optcal.app.output_set import write_output_set
    from optcal.app.score_job import score

    job = score(
        args.setup,
        args.data,
        add=args.add,
        pool=args.pool,
        monte_carlo=args.monte_carlo,
        seed=args.seed,
        progress=_progress(args, "score"),
        allow_duplicates=args.allow_duplicates,
    )
    files = job.files()
    if args.report:
        files.update(_rendered(job, _progress(args, "score")))
    write_output_set(args.out, files, job.inputs)
    print(job.summary())
    _print_written(args.out, [n for n in files if not n.startswith("figures/")])
    return 0


def _cmd_next(args) -> int:
    from optcal.app.next_job import next_poses

    job = next_poses(
        args.setup, args.data, n_next=args.poses, pool=args.pool, seed=args.seed, allow_duplicates=args.allow_duplicates
    )
    job.write(args.out)
    _print_warnings(job.warnings)
    print(job.summary())
    _print_written(args.out, list(job.files()))
    return 0 if job.calibration.converged else 1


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
        progress=_progress(args, "rehearse"),
    )
    files = job.files()
    if args.report:
        files.update(_rendered(job, _progress(args, "rehearse")))
    from optcal.app.output_set import write_output_set

    write_output_set(args.out, files, job.inputs)
    print(job.summary())
    _print_written(args.out, [n for n in files if not n.startswith(("figures/", "recording/"))] + (["recording/"] if job.bag else []))
    return job.exit_code


def _stiffness(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number >= 0 [N·m/rad], got {text!r}") from None
    if not value >= 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0 [N·m/rad], got {text!r}")
    return value


def _cmd_compare(args) -> int:
    from optcal.app.compare_job import compare

    job = compare(args.a, args.b, alpha=args.alpha)
    if args.out:
        job.write(args.out)
    print(job.summary())
    if args.out:
        _print_written(args.out, list(job.files()))
    return 0


def _cmd_validate(args) -> int:
    from optcal.app.output_set import write_output_set
    from optcal.app.validate_job import validate

    if args.report and args.out is None:
        raise ArgumentError("--report", "needs --out DIR (the folder of report.html)")
    job = validate(args.setup, args.calibration, args.data, session=args.session)
    files = job.files()
    if args.report:
        files.update(_rendered(job, _progress(args, "validate")))
    if args.out is not None:
        write_output_set(args.out, files, job.inputs)
    print(job.summary())
    if args.out is not None:
        _print_written(args.out, [n for n in files if not n.startswith("figures/")])
    return 0


def _cmd_compensate(args) -> int:
    from optcal.app.compensate_job import compensate

    job = compensate(
        args.setup, args.calibration, targets=args.targets, trajectory=args.trajectory, session=args.session
    )
    job.write(args.out)
    print(job.summary())
    _print_written(args.out, list(job.files()))
    return 0


def _cmd_extract(args) -> int:
    from optcal.app.extract_job import extract
    from optcal.app.output_set import write_output_set

    job = extract(args.setup, args.recording, plan=args.plan)
    files = job.files()
    if args.report:
        files.update(_rendered(job, _progress(args, "extract")))
    write_output_set(args.out, files, job.inputs)
    print(job.summary())
    _print_written(args.out, [n for n in files if not n.startswith("figures/")])
    return 0


def _alpha(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number in (0, 1), got {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1), got {text!r}")
    return value


def _cmd_demo(args) -> int:
    from optcal.app.demo import run_demo

    run_demo(args.out, seed=args.seed)
    return 0


def _cmd_models(args) -> int:
    from optcal.models import MODELS

    for entry in MODELS.values():
        print(f"{entry.name:<12} {entry.description}")
    return 0


def _sub(sub, name: str, help: str, description: str, example: str):
    return sub.add_parser(
        name,
        help=help,
        description=description,
        epilog=f"example:\n  {example}\n\n{EXIT_CODES}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def _common(p, seed_help: str = "seed (default 0)") -> None:
    p.add_argument("--seed", type=_seed, default=0, help=seed_help)
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")


def _calibrated(p, session_help: str) -> None:
    """The arguments of a command on a finished calibration: its setup, its file, which session."""
    p.add_argument("--setup", required=True, help="setup file (TOML): the calibration's")
    p.add_argument("--calibration", required=True, help="calibration.json (or the folder holding it)")
    p.add_argument("--session", default=None, help=session_help)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="optcal",
        description="Calibrate a robot limb measured by another robot: plan a session, score a dataset, calibrate.",
        epilog=f"example:\n  optcal demo\n  optcal calibrate --help\n\n{EXIT_CODES}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    p = _sub(
        sub,
        "calibrate",
        "estimate offsets, base and tool from measured poses",
        "Calibrate the limb on measured poses: joint offsets, base and tool frames (and geometry, with "
        "[model] geometry), with honest stds, what the data cannot identify, residuals and outliers. "
        "Writes calibration.json, offsets.csv and calibrated.urdf into --out.",
        "optcal calibrate --setup examples/setup.toml --data examples/measurements.csv --out out/cal --report",
    )
    p.add_argument("--setup", required=True, help="setup file (TOML)")
    p.add_argument(
        "--data",
        required=True,
        nargs="+",
        help="measurement file(s) (CSV: joints deg, x y z mm, a b c deg; an optional session column); "
        "several files: each its own session (own base frame, shared offsets)",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--method",
        default="lm",
        choices=["lm", "two-step"],
        help="lm: joint weighted least squares (default); two-step: the paper's algorithm (baseline)",
    )
    p.add_argument(
        "--loss",
        default="linear",
        choices=["linear", "huber", "soft_l1", "cauchy"],
        help="robust loss on the data rows, scale 2 sigma of the noise model (lm only; default linear)",
    )
    p.add_argument("--strict", action="store_true", help="a pose outside the joint limits is an error")
    p.add_argument(
        "--holdout",
        type=float,
        default=0.0,
        help="fraction of poses held out to validate every geometry level, e.g. 0.2 (default 0: none)",
    )
    p.add_argument("--report", action="store_true", help="also write report.html (self-contained) and figures/")
    p.add_argument(
        "--std-from",
        default="model",
        choices=["model", "residuals"],
        help="stds from the noise model (default) or scaled by the residuals",
    )
    p.add_argument(
        "--noise-from-data",
        action="store_true",
        help="stds and outlier test from a robust (MAD) scale of the residuals (also [noise] estimate = true)",
    )
    p.add_argument(
        "--max-evaluations",
        type=_count(1),
        default=None,
        help="cap on the lm solver's residual evaluations (default [model] max_evaluations, else 200)",
    )
    p.add_argument(
        "--allow-duplicates", action="store_true", help="accept identical measured rows (default: an error)"
    )
    p.add_argument(
        "--base-joint",
        action="store_true",
        help="calibrated_full.urdf gets the measured base as a fixed joint from a 'world' link to the URDF's root",
    )
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    _common(p, "seed of the held-out split (default 0)")
    p.set_defaults(func=_cmd_calibrate)

    p = _sub(
        sub,
        "validate",
        "a calibration's errors on independent poses: as is, re-registered, and the nominal (before)",
        "Validate a calibration on measurements it has not seen (another session, another day): per pose the "
        "position and orientation errors of the calibrated model as is, of the calibrated robot with base and "
        "tool re-registered on these poses (robot parameters fixed), and of the nominal robot re-registered "
        "the same way (the before); mean, rms, max and 95th percentile against the noise floor. A 'cycle' "
        "column or repeated pose labels add the ISO 9283 figures (AP, RP per pose, AD, RD between poses), "
        "before and after. Writes validation.json into --out.",
        "optcal validate --setup examples/setup.toml --calibration out/cal/calibration.json "
        "--data out/day2.csv --out out/val --report",
    )
    _calibrated(p, "the calibration's session whose base 'as is' uses (with several)")
    p.add_argument("--data", required=True, help="measurement file of the validation poses (CSV)")
    p.add_argument("--out", default=None, help="output folder for validation.json (default: print only)")
    p.add_argument("--report", action="store_true", help="also write report.html and figures/ (needs --out)")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    p.set_defaults(func=_cmd_validate)

    p = _sub(
        sub,
        "compensate",
        "joint commands that bring the calibrated limb where the nominal model would put it",
        "Compensate joint commands with the calibrated model: per target the encoder commands (t = q + dq) that "
        "bring the calibrated limb to the nominal model's tool pose at the commanded joints (or to given tool "
        "poses: x, y, z, a, b, c columns), within the joint limits or refused with the target named; with "
        "[model] compliance the load (fx … mz columns) and gravity deflection compensated too. Writes "
        "compensated.csv and compensation.json (with --trajectory also compensated_trajectory.yaml) into --out.",
        "optcal compensate --setup examples/setup.toml --calibration out/cal/calibration.json "
        "--trajectory out/iso/leg_trajectory.yaml --out out/comp",
    )
    _calibrated(p, "the calibration's session (mounting) to compensate for (with several)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--targets", help="CSV of commanded joints (and optional tool poses), the setup's units")
    what.add_argument("--trajectory", help="a ROS 2 JointTrajectory YAML (leg_trajectory.yaml)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    p.set_defaults(func=_cmd_compensate)

    p = _sub(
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
    _common(p, "noise seed (default 0)")
    p.set_defaults(func=_cmd_simulate)

    p = _sub(
        sub,
        "plan",
        "plan the measurement poses of a lab session (the shared workspace)",
        "Plan the poses to measure: candidates near the limb's joint limits, kept where the measurer can "
        "follow and the bodies keep clear, the subset that maximises the criterion, with a certified bound "
        "and baselines. Writes plan.csv, plan.json (and sweep.csv) into --out.",
        "optcal plan --setup examples/setup.toml --poses 30 --out out/plan --sweep 10:80",
    )
    p.add_argument("--setup", required=True, help="setup file (TOML): robot, measurer, base, tool, [plan]")
    p.add_argument("--poses", type=_count(1), help="number of poses to plan")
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
    p.add_argument("--pool", type=_count(1), default=None, help="candidate pool size (default 20000)")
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
    p.add_argument("--sweep", type=_sweep, help="MIN:MAX: predicted std of every parameter against the plan size")
    p.add_argument(
        "--iso9283",
        action="store_true",
        help="plan the ISO 9283 pose test instead: the largest cube in the shared workspace, P1-P5 on a diagonal "
        "plane at one orientation, --cycles cycles chained as a session (no --poses)",
    )
    p.add_argument("--cycles", type=_count(2), default=None, help="cycles of the ISO 9283 test (default 30, the standard's)")
    p.add_argument("--report", action="store_true", help="also write report.html and figures/")
    p.add_argument(
        "--backend",
        choices=["numpy", "torch"],
        default=None,
        help="kinematics of the pool's information blocks (default: the fastest available)",
    )
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    _common(p, "candidate pool seed (default 0)")
    p.set_defaults(func=_cmd_plan, seed=None)  # None: not given (--check refuses it), else 0

    p = _sub(
        sub,
        "score",
        "score a pose list or measurement file: precision, gaps, poses to add",
        "Score a dataset: observability, the predicted std of every parameter, what cannot be identified, "
        "D-efficiency against an optimised plan and the bound, each pose's leverage, the best poses to add; "
        "with measurements the noise check and outliers. Writes score.json (and add.csv) into --out.",
        "optcal score --setup examples/setup.toml --data examples/measurements.csv --out out/score --add 5",
    )
    p.add_argument("--setup", required=True, help="setup file (TOML)")
    p.add_argument("--data", required=True, help="pose list or measurement file (CSV)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--add", type=_count(0), default=0, help="suggest the K best feasible poses to add (default 0)")
    p.add_argument(
        "--pool", type=_count(1), default=20000, help="candidate pool for --add and D-efficiency (default 20000)"
    )
    p.add_argument(
        "--monte-carlo",
        type=_count(0),
        default=0,
        help="simulate N sessions: empirical vs predicted std (default 0)",
    )
    p.add_argument("--report", action="store_true", help="also write report.html and figures/")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    p.add_argument(
        "--allow-duplicates", action="store_true", help="accept identical measured rows (default: an error)"
    )
    _common(p)
    p.set_defaults(func=_cmd_score)

    p = _sub(
        sub,
        "next",
        "the next best poses after those measured, and whether to stop",
        "Adaptive session: calibrate what has been measured (lm, the datum rule), then pick the K best next "
        "poses from a fresh feasible pool with the Jacobians at the current estimate (greedy D, the measured "
        "poses forced), chained as the rest of the session on the same bolt-up (the measured rows' iiwa "
        "branch from their a1..a7, from the last measured pose back to where the session began, the iiwa's "
        "joints at the estimate; new labels after the file's). A half-filled template is read: rows with "
        "every measurement cell empty are left out (counted). Writes next.csv (a pose list with the "
        "measurer's a1..a7), next.json and the session files into --out and prints the predicted stds "
        "after them. With "
        "[session] target_std = { offset_deg = 0.01, base_mm = 0.05 } (per group or per parameter name) it "
        "says 'stop: every target met' or how many more poses it predicts. Exit 1 when the calibration "
        "did not converge (files written).",
        "optcal next --setup examples/setup.toml --data measured.csv --out out/next --poses 3",
    )
    p.add_argument("--setup", required=True, help="setup file (TOML)")
    p.add_argument("--data", required=True, help="measurement file of the poses measured so far (CSV)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--poses", type=_count(1), default=1, help="how many next poses K (default 1)")
    p.add_argument("--pool", type=_count(1), default=20000, help="candidate pool (default 20000)")
    p.add_argument(
        "--allow-duplicates", action="store_true", help="accept identical measured rows (default: an error)"
    )
    _common(p, "candidate pool seed (default 0)")
    p.set_defaults(func=_cmd_next)

    p = _sub(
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
        type=_stiffness,
        default=None,
        metavar="K",
        help="null-space stiffness [N·m/rad] holding the measurer's elbow on the planned path (default 0: free)",
    )
    p.add_argument("--no-recording", action="store_true", help="write no ROS 2 bag")
    p.add_argument("--report", action="store_true", help="also write report.html and figures/")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    _common(p, "seed of the recording's instrument noise (default 0)")
    p.set_defaults(func=_cmd_rehearse)

    p = _sub(
        sub,
        "compare",
        "compare two calibrations: same robot, same calibration?",
        "Compare two calibrations of one limb (two calibration.json files, or their folders): each "
        "parameter's difference B - A with its combined std, a chi-square test of 'same robot, same "
        "calibration' on the offsets and geometry the data determine in both (full covariance from the "
        "files' correlation matrices), the frames tested apart (a re-mounted limb has a new base by design), "
        "and the parameters that differ (two-sided z test at alpha / k, Bonferroni). Prints the summary; "
        "with --out writes compare.json. Exit 0 whatever the verdict; 2 when the files calibrate different "
        "robots or parameter sets.",
        "optcal compare out/day1/calibration.json out/day2/calibration.json --out out/compare",
    )
    p.add_argument("a", help="calibration A: a calibration.json (or the folder holding it)")
    p.add_argument("b", help="calibration B: a calibration.json (or the folder holding it)")
    p.add_argument("--out", default=None, help="output folder for compare.json (default: print only)")
    p.add_argument("--alpha", type=_alpha, default=0.01, help="level of every test (default 0.01)")
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    p.set_defaults(func=_cmd_compare)

    p = _sub(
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

    p = _sub(
        sub,
        "demo",
        "plan, simulate and calibrate the built-in AR-601M + iiwa default",
        "The whole lab workflow on the built-in default with a known answer: plan 30 poses, score them, "
        "simulate a session with the paper's Table II offsets, calibrate (lm, two-step, with a datum), report.",
        "optcal demo --out out/demo",
    )
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    _common(p, "noise seed (default 0)")
    p.set_defaults(func=_cmd_demo)

    p = _sub(sub, "models", "list the built-in robot models", "List the built-in robot models.", "optcal models")
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    p.set_defaults(func=_cmd_models)
    return parser


def main(argv=None) -> int:
    """Entry point; returns the exit code (0 ok, 1 not converged, 2 bad input, 3 unexpected error).

    Output into a pipe its reader closed (``| head -1``) is dropped quietly: the command's own code."""
    from optcal.app.closed_pipe import closed_pipe_tolerated

    with closed_pipe_tolerated():
        return _run(argv)


def _run(argv) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, --version, or a one-line argparse error
        return int(stop.code or 0)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return args.func(args)
    except ArgumentError as err:
        flag = _FLAGS.get(err.argument or "")
        print(f"optcal: error: {err.for_flag(flag) if flag else err}", file=sys.stderr)
        return 2
    except OptcalError as err:
        print(f"optcal: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("optcal: interrupted", file=sys.stderr)
        return 130
    except Exception as err:
        if getattr(args, "debug", False):
            traceback.print_exc()
        where = traceback.extract_tb(err.__traceback__)[-1]
        print(
            f"optcal: unexpected error: {type(err).__name__}: {' '.join(str(err).split())} "
            f"(at {where.filename.rsplit('/', 1)[-1]}:{where.lineno}; rerun with --debug for the traceback "
            f"and report it to {ISSUES})",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
