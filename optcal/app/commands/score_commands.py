"""The commands that rate and extend a dataset: ``score``, ``next``.

Each command: ``add_<command>(sub)`` defines its arguments, ``_cmd_<command>(args)`` runs its job
(imported on call, so ``--help`` loads no job).
"""

from __future__ import annotations

from optcal.app.commands.cli_arguments import add_common, parse_count, sub_command
from optcal.app.commands.cli_output import (
    job_files,
    listed,
    print_warnings,
    print_written,
    progress_of,
    written_names,
)

__all__ = ["add_next", "add_score"]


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
        progress=progress_of(args, "score"),
        allow_duplicates=args.allow_duplicates,
        compare_plan=args.compare_plan,
    )
    files = job_files(args, job, "score")
    write_output_set(args.out, files, job.inputs)
    print(job.summary())
    print_written(args.out, listed(files))
    return 0


def _cmd_next(args) -> int:
    from optcal.app.next_job import next_poses

    job = next_poses(
        args.setup, args.data, n_next=args.poses, pool=args.pool, seed=args.seed, allow_duplicates=args.allow_duplicates
    )
    names = written_names(args.out, job)
    print_warnings(job.warnings)
    print(job.summary())
    print_written(args.out, names)
    return 0 if job.calibration.converged else 1


def add_score(sub) -> None:
    """``optcal score``: its arguments."""
    p = sub_command(
        sub,
        "score",
        "score a pose list or measurement file: precision, gaps, poses to add",
        "Score a dataset: observability, the predicted std of every parameter, what cannot be identified, "
        "D-efficiency against the certified bound (no plan of that size from the pool can beat it; with "
        "--compare-plan also against an optimised plan of the same size), each pose's leverage, the best poses "
        "to add; with measurements the noise check and outliers. Writes score.json (and add.csv) into --out.",
        "optcal score --setup examples/setup.toml --data examples/measurements.csv --out out/score --add 5",
    )
    p.add_argument("--setup", required=True, help="setup file (TOML)")
    p.add_argument("--data", required=True, help="pose list or measurement file (CSV)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--add", type=parse_count(0), default=0, help="suggest the K best feasible poses to add (default 0)")
    p.add_argument(
        "--pool", type=parse_count(1), default=20000, help="candidate pool for --add and D-efficiency (default 20000)"
    )
    p.add_argument(
        "--monte-carlo",
        type=parse_count(0),
        default=0,
        help="simulate N sessions: empirical vs predicted std (default 0)",
    )
    p.add_argument(
        "--compare-plan",
        action="store_true",
        help="also plan an optimised plan of the same size and give the D-efficiency against it (~1 s more; "
        "default: against the certified bound only, which no plan can beat)",
    )
    p.add_argument("--report", action="store_true", help="also write report.html and figures/")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    p.add_argument(
        "--allow-duplicates", action="store_true", help="accept identical measured rows (default: an error)"
    )
    add_common(p)
    p.set_defaults(func=_cmd_score)


def add_next(sub) -> None:
    """``optcal next``: its arguments."""
    p = sub_command(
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
    p.add_argument("--poses", type=parse_count(1), default=1, help="how many next poses K (default 1)")
    p.add_argument("--pool", type=parse_count(1), default=20000, help="candidate pool (default 20000)")
    p.add_argument(
        "--allow-duplicates", action="store_true", help="accept identical measured rows (default: an error)"
    )
    add_common(p, "candidate pool seed (default 0)")
    p.set_defaults(func=_cmd_next)
