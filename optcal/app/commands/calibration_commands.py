"""The commands on calibrations: ``calibrate``, ``validate``, ``compensate``, ``compare``.

Each command: ``add_<command>(sub)`` defines its arguments, ``_cmd_<command>(args)`` runs its job
(imported on call, so ``--help`` loads no job).
"""

from __future__ import annotations

from optcal.app.commands.cli_arguments import (
    add_calibration_arguments,
    add_common,
    parse_alpha,
    parse_count,
    sub_command,
)
from optcal.app.commands.cli_output import job_files, listed, print_warnings, print_written, written_names
from optcal.app.commands.shallow_imports import shallow_imports
from optcal.errors import ArgumentError

__all__ = ["add_calibrate", "add_compare", "add_compensate", "add_validate"]


def _cmd_calibrate(args) -> int:
    shallow_imports()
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
    print_warnings(job.warnings)
    files = job_files(args, job, "calibrate")
    from optcal.app.output_set import write_output_set

    write_output_set(args.out, files, job.inputs)
    print(job.summary())
    print_written(args.out, listed(files))
    return 0 if job.converged else 1


def _cmd_validate(args) -> int:
    from optcal.app.output_set import write_output_set
    from optcal.app.validate_job import validate

    if args.report and args.out is None:
        raise ArgumentError("--report", "needs --out DIR (the folder of report.html)")
    job = validate(args.setup, args.calibration, args.data, session=args.session)
    files = job_files(args, job, "validate")
    if args.out is not None:
        write_output_set(args.out, files, job.inputs)
    print(job.summary())
    if args.out is not None:
        print_written(args.out, listed(files))
    return 0


def _cmd_compensate(args) -> int:
    from optcal.app.compensate_job import compensate

    job = compensate(
        args.setup, args.calibration, targets=args.targets, trajectory=args.trajectory, session=args.session
    )
    names = written_names(args.out, job)
    print(job.summary())
    print_written(args.out, names)
    return 0


def _cmd_compare(args) -> int:
    from optcal.app.compare_job import compare

    job = compare(args.a, args.b, alpha=args.alpha)
    names = written_names(args.out, job) if args.out else []
    print(job.summary())
    if args.out:
        print_written(args.out, names)
    return 0


def add_calibrate(sub) -> None:
    """``optcal calibrate``: its arguments."""
    p = sub_command(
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
        type=parse_count(1),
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
    add_common(p, "seed of the held-out split (default 0)")
    p.set_defaults(func=_cmd_calibrate)


def add_validate(sub) -> None:
    """``optcal validate``: its arguments."""
    p = sub_command(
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
    add_calibration_arguments(p, "the calibration's session whose base 'as is' uses (with several)")
    p.add_argument("--data", required=True, help="measurement file of the validation poses (CSV)")
    p.add_argument("--out", default=None, help="output folder for validation.json (default: print only)")
    p.add_argument("--report", action="store_true", help="also write report.html and figures/ (needs --out)")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    p.set_defaults(func=_cmd_validate)


def add_compensate(sub) -> None:
    """``optcal compensate``: its arguments."""
    p = sub_command(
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
    add_calibration_arguments(p, "the calibration's session (mounting) to compensate for (with several)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--targets", help="CSV of commanded joints (and optional tool poses), the setup's units")
    what.add_argument("--trajectory", help="a ROS 2 JointTrajectory YAML (leg_trajectory.yaml)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    p.set_defaults(func=_cmd_compensate)


def add_compare(sub) -> None:
    """``optcal compare``: its arguments."""
    p = sub_command(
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
    p.add_argument("--alpha", type=parse_alpha, default=0.01, help="level of every test (default 0.01)")
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    p.set_defaults(func=_cmd_compare)
