"""What every command prints and renders: progress, report files, warnings, files written."""

from __future__ import annotations

import sys

__all__ = ["job_files", "listed", "print_warnings", "print_written", "progress_of", "written_names"]


def progress_of(args, label: str):
    from optcal.app.progress import Progress

    return Progress(label, enabled=True if args.progress else None)


def job_files(args, job, label: str) -> dict:
    """The job's files and, with ``--report``, its report's (``report.html``, ``figures/``), rendered
    with a progress line (rendering takes seconds)."""
    files = job.files()
    if args.report:
        progress = progress_of(args, label)
        progress("rendering the report", 0, 1)
        files.update(job.render_report().files())
        progress("rendering the report", 1, 1)
    return files


def listed(files, hidden: tuple[str, ...] = ("figures/",)) -> list[str]:
    """The names the 'wrote' line lists: those under ``hidden`` (the report's figures) not one by one."""
    return [n for n in files if not n.startswith(hidden)]


def print_warnings(lines) -> None:
    for line in lines:
        print(f"optcal: warning: {line}", file=sys.stderr)


def print_written(out, names) -> None:
    print(f"wrote {out}/" + ", ".join(names))


def written_names(out, job) -> list[str]:
    """Write the job's files into ``out`` (``job.write``: rendered once) and return their names, for
    :func:`print_written` (a second ``job.files()`` would render a long trajectory's YAML and JSON again)."""
    from pathlib import Path

    return [p.relative_to(Path(out)).as_posix() for p in job.write(out)]
