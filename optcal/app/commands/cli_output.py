"""What every command prints and renders: progress, report files, warnings, files written."""

from __future__ import annotations

import sys

__all__ = ["print_warnings", "print_written", "progress_of", "rendered_report"]


def progress_of(args, label: str):
    from optcal.app.progress import Progress

    return Progress(label, enabled=True if args.progress else None)


def rendered_report(job, progress) -> dict:
    """The job's report files, with its progress line (rendering takes seconds)."""
    progress("rendering the report", 0, 1)
    files = job.render_report().files()
    progress("rendering the report", 1, 1)
    return files



def print_warnings(lines) -> None:
    for line in lines:
        print(f"optcal: warning: {line}", file=sys.stderr)


def print_written(out, names) -> None:
    print(f"wrote {out}/" + ", ".join(names))
