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

from optcal.app.commands.calibration_commands import add_calibrate, add_compare, add_compensate, add_validate
from optcal.app.commands.cli_arguments import EXIT_CODES
from optcal.app.commands.demo_commands import add_demo, add_models
from optcal.app.commands.lab_commands import add_extract, add_rehearse, add_simulate
from optcal.app.commands.plan_commands import add_plan
from optcal.app.commands.score_commands import add_next, add_score
from optcal.errors import ArgumentError, OptcalError
from optcal.option_words import worded_as_flags

__all__ = ["main"]

ISSUES = "the optcal issue tracker (with the command, the setup and the data)"
# the subcommands, in the order ``optcal --help`` lists them
COMMANDS = (
    add_calibrate,
    add_validate,
    add_compensate,
    add_simulate,
    add_plan,
    add_score,
    add_next,
    add_rehearse,
    add_compare,
    add_extract,
    add_demo,
    add_models,
)

# library argument -> the flag that sets it (ArgumentError messages, and the advice of core and
# planner messages: optcal.option_words)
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
    "plan": "--plan",
    "base_joint": "--base-joint",
    # switches: the whole assignment a library caller writes
    "session=False": "optcal plan --no-session",
    "unchecked=True": "--unchecked",
    "compare_plan=True": "--compare-plan",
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


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="optcal",
        description="Calibrate a robot limb measured by another robot: plan a session, score a dataset, calibrate.",
        epilog=f"example:\n  optcal demo\n  optcal calibrate --help\n\n{EXIT_CODES}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv=None) -> int:
    """Entry point; returns the exit code (0 ok, 1 not converged, 2 bad input, 3 unexpected error).

    Output into a pipe its reader closed (``| head -1``) is dropped quietly: the command's own code.
    BLAS runs on one thread unless the user set a count (:mod:`optcal.app.blas_threads`)."""
    from optcal.app.blas_threads import one_blas_thread
    from optcal.app.closed_pipe import closed_pipe_tolerated

    one_blas_thread()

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
        with worded_as_flags(_FLAGS):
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
